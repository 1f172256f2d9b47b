"""A KITTI ROS 2 bag: frames and ground truth for the algorithm, every topic for the bus."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

from .. import topics
from ..bagtools import BagReader
from ..calibration import intrinsics_from_camera_info
from ..errors import ImageEncodingError
from ..images import image_to_bgr
from ..types import CameraIntrinsics, Frame, StampedPosition, stamp_to_ns
from ._base import PassthroughTopic, SourceItem

log = logging.getLogger(__name__)


class BagSource:
    kind = "bag"

    def __init__(self, path: str | Path, start_s: float = 0.0, max_frames: int | None = None) -> None:
        self.reader = BagReader(path)
        self.image_topic = self.reader.require_topic(topics.KITTI_IMAGE.name, topics.KITTI_IMAGE.type_name)
        self.has_ground_truth = topics.GT_POSE.name in self.reader.topics
        if self.has_ground_truth:
            self.reader.require_topic(topics.GT_POSE.name, topics.GT_POSE.type_name)
        self.start_ns = self.reader.start_ns + round(start_s * 1e9)
        self.max_frames = max_frames
        self.frame_count: int | None = (
            self.image_topic.count if max_frames is None else min(max_frames, self.image_topic.count)
        )
        self.name = f"bag {self.reader.path.name}"
        self.passthrough_topics = [
            PassthroughTopic(topic.name, topic.msgtype, topic.qos) for topic in self.reader.topics.values()
        ]
        self.intrinsics = self._recorded_intrinsics()

    def _recorded_intrinsics(self) -> CameraIntrinsics | None:
        info = topics.KITTI_CAMERA_INFO
        if info.name not in self.reader.topics:
            return None
        for _, _, raw in self.reader.messages([info.name]):
            return intrinsics_from_camera_info(self.reader.deserialize(raw, info.type_name))
        return None

    def items(self) -> Iterator[SourceItem]:
        index = 0
        reported_bad_encoding = False
        for topic, log_ns, raw in self.reader.messages(start_ns=self.start_ns):
            offset_s = (log_ns - self.start_ns) / 1e9
            item = SourceItem(offset_s, passthrough=(topic.name, raw))
            if topic.name == topics.KITTI_IMAGE.name:
                if index == self.max_frames:
                    return
                msg = self.reader.deserialize(raw, topic.msgtype)
                try:
                    image = image_to_bgr(msg)
                except ImageEncodingError as err:
                    if not reported_bad_encoding:
                        log.error("%s: skipping frames: %s", topic.name, err)
                        reported_bad_encoding = True
                else:
                    stamp_ns = stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
                    item = item._replace(frame=Frame(index, stamp_ns, image))
                    index += 1
            elif topic.name == topics.GT_POSE.name:
                item = item._replace(ground_truth=pose_to_position(self.reader.deserialize(raw, topic.msgtype)))
            yield item

    def close(self) -> None:
        self.reader.close()


def pose_to_position(msg: object) -> StampedPosition:
    """A PoseStamped (rclpy or rosbags) -> StampedPosition in the same frame."""
    stamp, pose = msg.header.stamp, msg.pose  # type: ignore[attr-defined]
    p, q = pose.position, pose.orientation
    return StampedPosition(stamp_to_ns(stamp.sec, stamp.nanosec), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
