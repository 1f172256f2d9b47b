"""Pose and point messages <-> the project's values, in one place for every node.

The readers take rclpy and rosbags message objects alike (they only read attributes).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose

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
