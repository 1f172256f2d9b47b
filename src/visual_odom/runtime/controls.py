"""What the web viewer may ask of the runtime, and what it can read back.

The viewer reads images, estimates and ground truth from the ROS 2 topics like any node; this
interface carries only what is not on the bus: source and student-process control and state.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from pathlib import Path
from typing import Literal, NamedTuple, Protocol

from ..sources import SourceKind
from ..types import Frame, StampedPose

StudentState = Literal["none", "running", "finished", "crashed", "stopped", "could not start"]
"""No student file; its process runs; it ended by itself with exit code 0; it ended otherwise
(an exception, an exit code, a signal); we stopped it; it could not be started (its file is
missing or does not compile)."""

FrameAgain = Callable[[], Frame | None]
"""Reads one frame from its source again (None if it cannot be had any more)."""

STALL_S = 3.0
"""A running student with frames coming and no estimate for this long reads "no estimate for N s"."""


class SourceStatus(NamedTuple):
    name: str
    """What is playing, e.g. ``bag kitti00.db3`` or ``video creek.mp4``."""
    kind: SourceKind
    frame_index: int
    """Frames published so far in this pass (since the last rewind)."""
    frame_count: int | None
    """Frames the source holds; ``None`` where unknown (live)."""
    rate_hz: float
    """Measured rate of frames published, Hz."""
    playback_rate: float
    """Requested playback speed (1.0 = recorded speed)."""
    paused: bool
    loop: bool
    finished: bool
    has_ground_truth: bool
    run: int = 0
    """Counts the runs from frame 0 (Run, a source switch, a reload on save): a new value is a
    new run, whose trajectories start empty."""
    waiting_for: str | None = None
    """What the source holds its first frame for (someone to listen), in words; None when not waiting."""
    lockstep: bool = False
    frames_skipped: int = 0
    """Frames of this pass that went out and got no estimate while a later frame got one: the
    student was busy and never saw them."""


class StudentStatus(NamedTuple):
    state: StudentState
    exit_code: int | None
    path: str | None
    error: str | None = None
    """Crashed: the exception's last line (with file:line); could not start: why."""
    no_estimate_s: float | None = None
    """Running with frames coming and no estimate for this long (at least ``STALL_S``); else None."""
    reloads_on_save: bool = False
    """A saved change to the file starts a new run (``run`` without ``--no-reload``)."""


def describe_student(status: StudentStatus) -> str:
    """The student's state in words, the same in the page and the terminal."""
    if status.state == "running":
        if status.no_estimate_s is not None:
            return f"running, no estimate for {status.no_estimate_s:.0f} s"
        return "running"
    if status.state == "finished":
        return "finished (exit 0)"
    if status.state == "stopped":
        return "stopped by you"
    if status.state == "could not start":
        return f"could not start: {status.error}" if status.error else "could not start"
    if status.state == "crashed":
        text = f"crashed ({exit_description(status.exit_code)})"
        return f"{text}: {status.error}" if status.error else text
    return "none"


def exit_description(code: int | None) -> str:
    """``exit code 1`` or, for a process ended by a signal, ``killed by SIGKILL``."""
    if code is None:
        return "no exit code"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class RuntimeControls(Protocol):
    def source_status(self) -> SourceStatus: ...
    def student_status(self) -> StudentStatus: ...

    def pause(self) -> None: ...
    def resume(self) -> None: ...
    def step(self) -> None:
        """While paused, publish exactly one more frame (in lockstep: after the last one's estimate)."""
        ...

    def run_from_start(self) -> None:
        """A new run: stop the student, rewind the source to frame 0, forget what was recorded,
        start the student (which re-reads its file)."""
        ...

    def restart_source(self) -> None:
        """Rewind the source alone: the student keeps running with its state."""
        ...

    def set_lockstep(self, on: bool) -> None:
        """Hand each frame over once and wait for its estimate (a new run from frame 0)."""
        ...

    def set_playback_rate(self, rate: float) -> None: ...
    def set_loop(self, loop: bool) -> None: ...

    def available_sources(self) -> list[str]:
        """Names of the sources the user can switch to (the command line's and uploads)."""
        ...

    def switch_source(self, name: str) -> None: ...

    def use_video(self, path: Path) -> None:
        """Make this video file the source; raises ``VideoError`` and keeps the old one if bad."""
        ...

    def restart_student(self) -> None: ...
    def stop_student(self) -> None: ...

    def add_console_listener(self, listener: Callable[[str], None]) -> None:
        """Call ``listener`` with each line the student's process prints (stdout and stderr)."""
        ...

    def add_listener(self, listener: RuntimeListener) -> bool:
        """Hand ``listener`` what the runtime sends and receives, as it goes (in this process:
        nothing taken back from the bus a second time). False when the runtime sends nothing
        of its own: read the topics instead."""
        ...


class RuntimeListener(Protocol):
    """What a viewer in the runtime's process is handed, on the runtime's threads (store only)."""

    def on_frame(self, frame: Frame, again: FrameAgain | None) -> None:
        """A frame just sent (its array is not changed after); ``again`` reads it from its own
        source again (a bag's frames: ``FrameSource.frame_again``), so a listener need keep no
        copy; None when the source cannot."""

    def on_ground_truth(self, truth: StampedPose) -> None:
        """A ground-truth pose just sent (before its frame)."""

    def on_estimate(self, estimate: StampedPose) -> None:
        """A finite estimate received (any stamp)."""
