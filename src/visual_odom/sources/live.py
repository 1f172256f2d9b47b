"""Live input: whatever is published on the KITTI topics (e.g. ``visual-odom play`` elsewhere)."""

from __future__ import annotations

import queue
from collections.abc import Iterator

from rclpy.node import Node

from ..bus import topics
from ..bus.messages import pose_to_stamped
from ..calibration import intrinsics_from_camera_info
from ..types import CameraIntrinsics, Frame
from ._base import ImageFrames, PassthroughTopic, SourceItem, SourceKind

_STOP = None


class LiveSource:
    kind: SourceKind = "live"
    reads_frames_again = False
    name = "live KITTI topics"
    frame_count: int | None = None
    """Live input has no known end."""
    has_ground_truth = True

    def __init__(self, node: Node) -> None:
        self.passthrough_topics: list[PassthroughTopic] = []
        """Nothing to republish: the topics are live already."""
        self.intrinsics: CameraIntrinsics | None = None
        self._queue: queue.Queue[SourceItem | None] = queue.Queue(maxsize=30)
        self._index = 0
        self._images = ImageFrames(topics.KITTI_IMAGE.name)
        self._subscriptions = [
            topics.KITTI_IMAGE.subscription(node, self._on_image, raw=True),
            topics.GT_POSE.subscription(node, self._on_pose),
            topics.KITTI_CAMERA_INFO.subscription(node, self._on_camera_info),
        ]
        self._node = node

    def _put(self, item: SourceItem | None) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:  # the consumer is behind: drop the oldest, keep the newest
            self._queue.get_nowait()
            self._queue.put_nowait(item)

    def _on_image(self, raw: bytes) -> None:
        frame = self._images.frame(raw, self._index)
        if frame is not None:
            self._put(SourceItem(None, frame=frame))
            self._index += 1

    def _on_pose(self, msg: object) -> None:
        self._put(SourceItem(None, ground_truth=pose_to_stamped(msg)))

    def _on_camera_info(self, msg: object) -> None:
        self.intrinsics = intrinsics_from_camera_info(msg)

    def items(self) -> Iterator[SourceItem]:
        self._index = 0
        while (item := self._queue.get()) is not _STOP:
            yield item

    def frame_again(self, number: int) -> Frame | None:
        """None: live topics are gone once sent."""
        return None

    def close(self) -> None:
        self._put(_STOP)
        for subscription in self._subscriptions:
            self._node.destroy_subscription(subscription)
