"""What a run produced: frames, estimates and ground truth by stamp; written with ``--out``."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from ..trajectory.files import write_tum
from ..types import StampedPose


class Recorder:
    """Collects estimates and ground truth, both keyed by the stamp of the frame they belong to."""

    def __init__(self, ros_domain_id: int | None = None) -> None:
        self._lock = threading.Lock()
        self.ros_domain_id = ros_domain_id
        """The ROS_DOMAIN_ID the run used (``run.json`` says it)."""
        self._clear()

    def _clear(self) -> None:
        """The state of a new recorder: what ``reset`` returns to."""
        self.last_frame_stamp: int | None = None
        self.published_at: dict[int, float] = {}
        """``time.monotonic()`` at which each frame went out, by stamp (for latency figures)."""
        self.orientations: dict[int, tuple[float, float, float, float]] = {}
        """Quaternions (x, y, z, w) of estimates whose solution also published a pose."""
        self.processing_ms: list[float] = []
        """What the HAL measured per estimate (getImage() to showEstimatedPoint), ms."""
        self.estimated_at: dict[int, float] = {}
        """``time.monotonic()`` at which the first estimate of each stamp came in, since that
        frame last went out."""
        self.frames_published = 0
        self.lockstep_timeouts = 0
        """Frames that lockstep let go without an estimate (the timeout ran out)."""
        self.estimates: dict[int, StampedPose] = {}
        self.ground_truth: dict[int, StampedPose] = {}
        self.estimates_refused = 0
        """Estimates whose stamp is of no frame published in this pass."""
        self._started = time.monotonic()
        self._pass_stamps: list[int] = []
        """Stamps of the frames of the current pass, in the order they went out."""
        self._newest_answered = -1
        """Index in ``_pass_stamps`` of the newest frame that has an estimate."""
        self._pass_index: dict[int, int] = {}
        self.last_estimate_at: float | None = None
        self.unanswered_since: float | None = None
        """``time.monotonic()`` of the first frame sent after the last estimate (None: all answered)."""

    def add_frame(self, stamp_ns: int, number: int | None = None) -> None:
        """A frame went out; ``number`` 0 starts a new pass (a rewind, a loop)."""
        with self._lock:
            now = time.monotonic()
            self.frames_published += 1
            self.last_frame_stamp = stamp_ns
            self.published_at[stamp_ns] = now
            self.estimated_at.pop(stamp_ns, None)  # a looped source sends the stamp again
            if number == 0:
                self._pass_stamps, self._pass_index, self._newest_answered = [], {}, -1
            self._pass_index[stamp_ns] = len(self._pass_stamps)
            self._pass_stamps.append(stamp_ns)
            if self.unanswered_since is None:
                self.unanswered_since = now

    def frames_skipped(self) -> tuple[int, int]:
        """(frames of this pass the student never answered though it answered a later one,
        frames of this pass sent so far)."""
        with self._lock:
            answered = self._pass_stamps[: self._newest_answered + 1]
            return sum(1 for stamp in answered if stamp not in self.estimated_at), len(self._pass_stamps)

    def add_ground_truth(self, position: StampedPose) -> None:
        with self._lock:
            self.ground_truth[position.stamp_ns] = position

    def answered_since_sent(self, stamp_ns: int) -> bool:
        """An estimate of this frame, or of a later frame of its pass, came since it went out:
        a student that skipped it has moved on."""
        with self._lock:
            index = self._pass_index.get(stamp_ns)
            return stamp_ns in self.estimated_at or (index is not None and self._newest_answered >= index)

    def add_estimate(self, position: StampedPose) -> bool:
        """Keep an estimate of a frame published (or whose ground truth was) in this pass; False
        (and nothing kept) for any other stamp: another runtime's frame, or one from before a restart."""
        with self._lock:
            # a frame's truth goes out just before the frame: a node that answers the truth may be first
            if position.stamp_ns not in self.published_at and position.stamp_ns not in self.ground_truth:
                self.estimates_refused += 1
                return False
            now = time.monotonic()
            self.estimates[position.stamp_ns] = position
            self.estimated_at.setdefault(position.stamp_ns, now)
            self.last_estimate_at, self.unanswered_since = now, None
            index = self._pass_index.get(position.stamp_ns)
            if index is not None and index > self._newest_answered:
                self._newest_answered = index
            return True

    def reset(self) -> None:
        """Forget everything: the source started over."""
        with self._lock:
            self._clear()

    def add_processing_time(self, ms: float) -> None:
        with self._lock:
            self.processing_ms.append(ms)

    def add_orientation(self, pose: StampedPose) -> None:
        with self._lock:
            self.orientations[pose.stamp_ns] = pose.quat_xyzw

    def _estimate(self, stamp_ns: int) -> StampedPose:
        """The estimate of a stamp, with its orientation where the solution published one."""
        estimate = self.estimates[stamp_ns]
        quat = self.orientations.get(stamp_ns)
        return estimate if quat is None else estimate._replace(quat_xyzw=quat)

    def paired(self) -> tuple[list[StampedPose], list[StampedPose], bool]:
        """Estimates and the ground truth of the same frames, in stamp order, and whether every
        one of those estimates came with an orientation."""
        with self._lock:
            stamps = sorted(s for s in self.estimates if s in self.ground_truth)
            with_orientation = bool(stamps) and all(s in self.orientations for s in stamps)
            return (
                [self._estimate(s) for s in stamps],
                [self.ground_truth[s] for s in stamps],
                with_orientation,
            )

    def time_per_frame_ms(self) -> list[float]:
        """The solution's time per frame: as the HAL measured it, or, for a node without the
        HAL, from the frame going out to its estimate coming in (bus included)."""
        with self._lock:
            if self.processing_ms:
                return list(self.processing_ms)
        return self.turnaround_ms()

    def turnaround_ms(self) -> list[float]:
        """Per frame with an estimate: from the frame going out to its estimate coming in."""
        with self._lock:
            return [
                (self.estimated_at[stamp] - sent) * 1e3
                for stamp, sent in self.published_at.items()
                if stamp in self.estimated_at
            ]

    def summary(self) -> dict[str, object]:
        with self._lock:
            estimated = sum(1 for stamp in self.estimates if stamp in self.published_at)
            answered = self._pass_stamps[: self._newest_answered + 1]
            skipped = sum(1 for stamp in answered if stamp not in self.estimated_at)
            return {
                "frames_published": self.frames_published,
                "frames_with_estimate": estimated,
                "frames_skipped": skipped,
                "frames_with_ground_truth": len(self.ground_truth),
                "lockstep_timeouts": self.lockstep_timeouts,
                "estimates_refused": self.estimates_refused,
                "duration_s": round(time.monotonic() - self._started, 3),
                "ros_domain_id": self.ros_domain_id,
            }

    def write(self, out_dir: Path) -> None:
        """``estimated.tum``, ``groundtruth.tum`` (the frames that have an estimate) and ``run.json``."""
        out_dir.mkdir(parents=True, exist_ok=True)
        with self._lock:
            estimates = [self._estimate(s) for s in sorted(self.estimates)]
            truth = [self.ground_truth[s] for s in sorted(self.ground_truth) if s in self.estimates]
        write_tum(out_dir / "estimated.tum", estimates)
        write_tum(out_dir / "groundtruth.tum", truth)
        self.write_summary(out_dir)

    def write_summary(self, out_dir: Path) -> None:
        """``run.json`` alone (``eval --out`` writes its trajectories itself)."""
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "run.json").write_text(json.dumps(self.summary(), indent=2) + "\n")
