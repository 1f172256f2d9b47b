"""Live input: whatever is published on the KITTI topics (e.g. ``visual-odom play`` elsewhere)."""

from __future__ import annotations

import logging
import queue
from collections.abc import Iterator

from rclpy.node import Node

from .. import topics
from ..calibration import intrinsics_from_camera_info
from ..errors import ImageEncodingError
from ..images import IMAGE_TYPE, TYPESTORE, image_to_bgr
from ..types import CameraIntrinsics, Frame, stamp_to_ns
from ._base import PassthroughTopic, SourceItem
from .bag import pose_to_position

log = logging.getLogger(__name__)
_STOP = None


class LiveSource:
    kind = "live"
    name = "live KITTI topics"
    frame_count = None
    has_ground_truth = True
    passthrough_topics: list[PassthroughTopic] = []

    def __init__(self, node: Node) -> None:
        self.intrinsics: CameraIntrinsics | None = None
        self._queue: queue.Queue[SourceItem | None] = queue.Queue(maxsize=30)
        self._index = 0
        self._reported_bad_encoding = False
        self._subscriptions = [
            node.create_subscription(topics.KITTI_IMAGE.msg_type, topics.KITTI_IMAGE.name, self._on_image, topics.KITTI_IMAGE.qos, raw=True),
            node.create_subscription(topics.GT_POSE.msg_type, topics.GT_POSE.name, self._on_pose, topics.GT_POSE.qos),
            node.create_subscription(topics.KITTI_CAMERA_INFO.msg_type, topics.KITTI_CAMERA_INFO.name, self._on_camera_info, topics.KITTI_CAMERA_INFO.qos),
        ]
        self._node = node

    def _put(self, item: SourceItem | None) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:  # the consumer is behind: drop the oldest, keep the newest
            self._queue.get_nowait()
            self._queue.put_nowait(item)

    def _on_image(self, raw: bytes) -> None:
        msg = TYPESTORE.deserialize_cdr(raw, IMAGE_TYPE)
        try:
            image = image_to_bgr(msg)
        except ImageEncodingError as err:
            if not self._reported_bad_encoding:
                log.error("%s: skipping frames: %s", topics.KITTI_IMAGE.name, err)
                self._reported_bad_encoding = True
            return
        stamp_ns = stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
        self._put(SourceItem(None, frame=Frame(self._index, stamp_ns, image)))
        self._index += 1

    def _on_pose(self, msg: object) -> None:
        self._put(SourceItem(None, ground_truth=pose_to_position(msg)))

    def _on_camera_info(self, msg: object) -> None:
        self.intrinsics = intrinsics_from_camera_info(msg)

    def items(self) -> Iterator[SourceItem]:
        self._index = 0
        while (item := self._queue.get()) is not _STOP:
            yield item

    def close(self) -> None:
        self._put(_STOP)
        for subscription in self._subscriptions:
            self._node.destroy_subscription(subscription)
