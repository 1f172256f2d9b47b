"""The interface every input source implements."""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple, Protocol

from rclpy.qos import QoSProfile

from ..types import CameraIntrinsics, Frame, StampedPosition


class PassthroughTopic(NamedTuple):
    """A topic that a source republishes exactly as recorded (bag mode)."""

    name: str
    msgtype: str
    qos: QoSProfile


class SourceItem(NamedTuple):
    """One step of a source, in time order."""

    offset_s: float | None
    """When to emit it, in seconds since the source's start at recorded speed; ``None``: now."""
    frame: Frame | None = None
    ground_truth: StampedPosition | None = None
    passthrough: tuple[str, bytes] | None = None
    """(topic, raw CDR message) to publish as recorded."""


class FrameSource(Protocol):
    name: str
    """What the user picked, for status lines: ``bag kitti00`` or ``video creek.mp4``."""
    kind: str
    """``bag``, ``video`` or ``live``."""
    frame_count: int | None
    intrinsics: CameraIntrinsics | None
    """What the source itself knows of its camera (a bag's camera_info); ``None`` otherwise."""
    has_ground_truth: bool
    passthrough_topics: list[PassthroughTopic]

    def items(self) -> Iterator[SourceItem]:
        """A fresh pass over the source from its start (so a restart is another call)."""
        ...

    def close(self) -> None: ...
