"""Pose and point messages <-> the project's values, in one place for every node.

The readers take rclpy and rosbags message objects alike (they only read attributes).
"""

from __future__ import annotations

import logging
import math
import threading
from typing import ClassVar

import numpy as np
from geometry_msgs.msg import Pose
from rclpy.node import Node

from ..geometry import quat_xyzw_from_rotation
from ..types import StampedPose, stamp_to_ns


def pose_to_stamped(msg: object) -> StampedPose:
    """A PoseStamped -> StampedPose (position and orientation) in the same frame."""
    stamp, pose = msg.header.stamp, msg.pose  # type: ignore[attr-defined]
    p, q = pose.position, pose.orientation
    return StampedPose(stamp_to_ns(stamp.sec, stamp.nanosec), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))


def point_to_stamped(msg: object) -> StampedPose:
    """A PointStamped -> StampedPose (identity orientation) in the same frame."""
    stamp, p = msg.header.stamp, msg.point  # type: ignore[attr-defined]
    return StampedPose(stamp_to_ns(stamp.sec, stamp.nanosec), (p.x, p.y, p.z))


def pose_message(pose: np.ndarray) -> Pose:
    """The rclpy Pose of a 4×4 (or 3×4) ``[R|t]``."""
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose[:3, 3])
    o = msg.orientation
    o.x, o.y, o.z, o.w = quat_xyzw_from_rotation(pose[:3, :3])
    return msg


class FiniteMessages:
    """Positions from the bus (estimates, ground truth), refusing those with a NaN or infinite value.

    Any node on the domain may publish on these topics; a refused message is logged once
    per publishing node the graph shows (rclpy's message info names no publisher) and per
    process (the runtime and its viewer both listen), so a rogue node publishing NaN at 1 kHz
    costs one line, not a log full of them.
    """

    _reported_by_topic: ClassVar[dict[str, set[str]]] = {}
    _lock = threading.Lock()

    def __init__(self, node: Node, topic_name: str, log: logging.Logger) -> None:
        self._node = node
        self._topic_name = topic_name
        self._log = log
        self.refused = 0

    def point(self, msg: object) -> StampedPose | None:
        """A PointStamped as a StampedPose, or None (logged) when it is not finite."""
        return self._checked(point_to_stamped(msg))

    def pose(self, msg: object) -> StampedPose | None:
        """A PoseStamped as a StampedPose, or None (logged) when it is not finite."""
        return self._checked(pose_to_stamped(msg))

    def _checked(self, value: StampedPose) -> StampedPose | None:
        if all(math.isfinite(v) for v in (*value.xyz, *value.quat_xyzw)):
            return value
        self.refused += 1
        publishers = {
            f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            for info in self._node.get_publishers_info_by_topic(self._topic_name)
        }
        with FiniteMessages._lock:
            reported = FiniteMessages._reported_by_topic.setdefault(self._topic_name, set())
            new = publishers - reported
            first = not reported
            reported |= publishers or {"?"}
        if new or first:
            self._log.warning(
                "%s: ignoring messages with non-finite values (%s) from %s; logged once per publisher",
                self._topic_name,
                ", ".join(f"{v:g}" for v in value.xyz),
                ", ".join(sorted(new or publishers)) or "an unknown publisher",
            )
        return None
