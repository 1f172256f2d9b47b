"""The interface every input source implements, and the image decoding the bus sources share."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Literal, NamedTuple, Protocol

from rclpy.qos import QoSProfile

from ..bus.images import decode_image
from ..errors import ImageEncodingError
from ..types import CameraIntrinsics, Frame, StampedPose

log = logging.getLogger(__name__)


SourceKind = Literal["bag", "video", "live"]
"""The kinds of input: a recorded bag, a video file, topics published live by others."""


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
    ground_truth: StampedPose | None = None
    passthrough: tuple[str, bytes] | None = None
    """(topic, raw CDR message) to publish as recorded."""


class FrameSource(Protocol):
    name: str
    """What the user picked, for status lines: ``bag kitti00`` or ``video creek.mp4``."""
    kind: SourceKind
    """``bag``, ``video`` or ``live``."""
    frame_count: int | None
    intrinsics: CameraIntrinsics | None
    """What the source itself knows of its camera (a bag's camera_info); ``None`` otherwise."""
    has_ground_truth: bool
    passthrough_topics: list[PassthroughTopic]

    reads_frames_again: bool
    """Whether ``frame_again`` can read a frame a pass has yielded (a bag can; a video, whose
    seeking is not frame-exact, and live topics cannot): the viewer then keeps no copy of it."""

    def items(self) -> Iterator[SourceItem]:
        """A fresh pass over the source from its start (so a restart is another call)."""
        ...

    def frame_again(self, number: int) -> Frame | None:
        """Frame ``number`` of the passes so far, read from the source again (any thread); None
        when it cannot (see ``reads_frames_again``) or no pass has reached that frame."""
        ...

    def close(self) -> None: ...


class ImageFrames:
    """Image messages of one topic -> Frames; a bad encoding is logged once and its frames skipped."""

    def __init__(self, topic_name: str) -> None:
        self._topic_name = topic_name
        self._reported = False

    def frame(self, raw: bytes, index: int) -> Frame | None:
        """Frame ``index`` of a raw CDR ``sensor_msgs/msg/Image``; None when it cannot be decoded."""
        try:
            stamp_ns, image = decode_image(raw)
        except ImageEncodingError as err:
            if not self._reported:
                log.error("%s: skipping frames: %s", self._topic_name, err)
                self._reported = True
            return None
        return Frame(index, stamp_ns, image)
