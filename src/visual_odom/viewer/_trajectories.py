"""What the viewer knows of the two trajectories: stamped positions, pairing, export.

Positions here are in the ground-truth convention (camera 0's optical frame at frame 0, metres);
only the scene turns them into the display frame. Bus callbacks write, one viewer thread reads.

A trajectory *run* restarts when the source's stamps go back in time (it restarted, looped,
or a new source's stamps start earlier), as the ground truth or the input frames show: the old
runs are dropped and ``generation`` grows, so readers know to redraw. An estimate never restarts
a run: one older than the newest is kept aside (a few) and used only if the source restarts
before that stamp (its estimate can come before the restarted ground truth); any node on the
bus can publish one, and a stale stamp wiped the estimate before. A stamp equal to the newest
one replaces that point (a loop that is faster than the frames publishes the same frame's
estimate again).
"""

from __future__ import annotations

import threading
from collections import deque
from typing import NamedTuple

import numpy as np

from ..trajectory.files import format_tum
from ..types import StampedPose

_IDENTITY_XYZW = (0.0, 0.0, 0.0, 1.0)
STALE_KEPT = 64
"""Estimates older than the newest kept aside, in case the source restarted before them."""


class TrackRead(NamedTuple):
    generation: int
    start: int
    """Index of ``positions[0]`` in the run."""
    positions: np.ndarray
    """``(M, 3)`` optical-frame positions from ``start`` to the end of the run."""


class Pairs(NamedTuple):
    """Estimates matched to ground truth by stamp, in ground-truth order."""

    frames: np.ndarray
    """``(K,)`` index of each pair's frame in the ground-truth run."""
    ground_truth: np.ndarray
    """``(K, 3)``"""
    estimate: np.ndarray
    """``(K, 3)``"""


class PastRun(NamedTuple):
    """The estimate of an earlier run, kept (faded in the scene) to compare with the current one."""

    run: int
    positions: np.ndarray
    """``(N, 3)`` optical-frame positions, as the estimate was drawn."""
    ate_m: float | None
    """ATE RMSE against the ground truth, as published; None without ground truth."""
    ate_aligned_m: float | None
    """The same after the Sim(3) fit; None without a fit."""
    frames: int
    """Frames paired with the ground truth (or estimated, without it)."""


class _Track:
    def __init__(self) -> None:
        self.generation = 0
        self.stamps: list[int] = []
        self.positions: list[tuple[float, float, float]] = []
        self.orientations: list[tuple[float, float, float, float]] = []
        self.index_of: dict[int, int] = {}

    def add(
        self, stamp_ns: int, xyz: tuple[float, float, float], quat_xyzw: tuple[float, float, float, float]
    ) -> int:
        """Append (or replace the newest point); returns the point's index in the run."""
        if self.stamps and stamp_ns == self.stamps[-1]:
            self.positions[-1], self.orientations[-1] = xyz, quat_xyzw
            return len(self.stamps) - 1
        if self.stamps and stamp_ns < self.stamps[-1]:
            self.clear()
        self.index_of[stamp_ns] = len(self.stamps)
        self.stamps.append(stamp_ns)
        self.positions.append(xyz)
        self.orientations.append(quat_xyzw)
        return len(self.stamps) - 1

    def clear(self) -> None:
        self.generation += 1
        self.stamps.clear()
        self.positions.clear()
        self.orientations.clear()
        self.index_of.clear()

    def read(self, start: int) -> TrackRead:
        start = max(0, min(start, len(self.positions)))
        points = np.array(self.positions[start:], dtype=np.float64).reshape(-1, 3)
        return TrackRead(self.generation, start, points)

    def tum(self) -> str:
        return format_tum(map(StampedPose, self.stamps, self.positions, self.orientations))


class TrajectoryStore:
    """Ground truth and estimates of the current runs, safe to use from any thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._ground_truth = _Track()
        self._estimate = _Track()
        self._stale: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=STALE_KEPT)
        self._newest_frame_ns: int | None = None
        self.stale_estimates = 0
        """Estimates refused for a stamp older than the newest (and no restart since)."""

    # --- writers (bus callbacks)
    def add_ground_truth(
        self, stamp_ns: int, xyz: tuple[float, float, float], quat_xyzw: tuple[float, float, float, float]
    ) -> None:
        with self._lock:
            generation = self._ground_truth.generation
            self._ground_truth.add(stamp_ns, xyz, quat_xyzw)
            if self._ground_truth.generation != generation:
                self._restart_estimate(stamp_ns)

    def add_frame(self, stamp_ns: int) -> None:
        """An input frame went out: its stamp going back means the source restarted."""
        with self._lock:
            if self._newest_frame_ns is not None and stamp_ns < self._newest_frame_ns:
                self._restart_estimate(stamp_ns)
            self._newest_frame_ns = stamp_ns

    def add_estimate(self, stamp_ns: int, xyz: tuple[float, float, float]) -> None:
        with self._lock:
            track = self._estimate
            if track.stamps and stamp_ns < track.stamps[-1]:
                self._stale.append((stamp_ns, xyz))
                self.stale_estimates += 1
                return
            track.add(stamp_ns, xyz, _IDENTITY_XYZW)

    def _restart_estimate(self, from_ns: int) -> None:
        """The source restarted at ``from_ns``: a new estimate run, with the estimates of the
        new pass that came before we knew (caller holds the lock)."""
        self._estimate.clear()
        for stamp_ns, xyz in sorted(item for item in self._stale if item[0] >= from_ns):
            self._estimate.add(stamp_ns, xyz, _IDENTITY_XYZW)
        self._stale.clear()

    def reset(self) -> None:
        """Forget both runs (the Reset button, a source switch)."""
        with self._lock:
            self._ground_truth.clear()
            self._estimate.clear()
            self._stale.clear()
            self._newest_frame_ns = None

    def reset_estimate(self) -> None:
        """Forget the estimate only (the student restarted)."""
        with self._lock:
            self._estimate.clear()

    # --- readers
    def read_ground_truth(self, start: int) -> TrackRead:
        with self._lock:
            return self._ground_truth.read(start)

    def read_estimate(self, start: int) -> TrackRead:
        with self._lock:
            return self._estimate.read(start)

    def latest_ground_truth_pose(self) -> tuple[np.ndarray, tuple[float, float, float, float]] | None:
        with self._lock:
            track = self._ground_truth
            if not track.positions:
                return None
            return np.array(track.positions[-1]), track.orientations[-1]

    def at(
        self, stamp_ns: int
    ) -> tuple[tuple[np.ndarray, tuple[float, float, float, float]] | None, np.ndarray | None]:
        """The ground-truth pose (position, xyzw) and the estimated position of the frame
        stamped ``stamp_ns``, where this run has them."""
        with self._lock:
            gt, est = self._ground_truth, self._estimate
            g, e = gt.index_of.get(stamp_ns), est.index_of.get(stamp_ns)
            pose = None if g is None else (np.array(gt.positions[g]), gt.orientations[g])
            return pose, None if e is None else np.array(est.positions[e])

    def estimate_by_stamp(self) -> tuple[list[int], np.ndarray]:
        """Stamps and positions ``(N, 3)`` of the estimated run, in order."""
        with self._lock:
            est = self._estimate
            return list(est.stamps), np.array(est.positions, dtype=np.float64).reshape(-1, 3)

    def counts(self) -> tuple[int, int]:
        """(ground-truth points, estimated points) in the current runs."""
        with self._lock:
            return len(self._ground_truth.stamps), len(self._estimate.stamps)

    def pairs(self) -> Pairs:
        with self._lock:
            gt, est = self._ground_truth, self._estimate
            matched = sorted(
                (gt.index_of[stamp], i) for i, stamp in enumerate(est.stamps) if stamp in gt.index_of
            )
            frames = np.array([g for g, _ in matched], dtype=np.int64)
            gt_xyz = np.array([gt.positions[g] for g, _ in matched], dtype=np.float64).reshape(-1, 3)
            est_xyz = np.array([est.positions[e] for _, e in matched], dtype=np.float64).reshape(-1, 3)
        return Pairs(frames, gt_xyz, est_xyz)

    def ground_truth_tum(self) -> str:
        """The ground-truth run as TUM lines: ``stamp x y z qx qy qz qw``, stamp in seconds."""
        with self._lock:
            return self._ground_truth.tum()

    def estimate_tum(self) -> str:
        """The estimated run as TUM lines; estimates carry no orientation, so ``0 0 0 1``."""
        with self._lock:
            return self._estimate.tum()
