"""What the web viewer may ask of the runtime, and what it can read back.

The viewer reads images, estimates and ground truth from the ROS 2 topics like any node; this
interface carries only what is not on the bus: source and student-process control and state.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Literal, NamedTuple, Protocol

from ..sources import SourceKind

StudentState = Literal["none", "running", "exited", "crashed"]
"""No student file; its process runs; it ended with 0 or was stopped by us; it failed."""


class SourceStatus(NamedTuple):
    name: str
    """What is playing, e.g. ``bag kitti00.db3`` or ``video creek.mp4``."""
    kind: SourceKind
    frame_index: int
    """Frames published so far from this source (since its last restart)."""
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


class StudentStatus(NamedTuple):
    state: StudentState
    exit_code: int | None
    path: str | None


class RuntimeControls(Protocol):
    def source_status(self) -> SourceStatus: ...
    def student_status(self) -> StudentStatus: ...

    def pause(self) -> None: ...
    def resume(self) -> None: ...
    def step(self) -> None:
        """While paused, publish exactly one more frame (in lockstep: after the last one's estimate)."""
        ...

    def restart_source(self) -> None: ...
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
