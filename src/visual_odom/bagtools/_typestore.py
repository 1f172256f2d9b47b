"""rosbags' message definitions, for the bags this package reads and writes."""

from __future__ import annotations

from typing import Any

from rosbags.typesys import Stores, get_typestore

from ..types import ns_to_stamp

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""Humble's sensor and geometry messages are identical to these."""

_Header = TYPESTORE.types["std_msgs/msg/Header"]
_Time = TYPESTORE.types["builtin_interfaces/msg/Time"]


def header(stamp_ns: int, frame_id: str) -> Any:
    """A rosbags ``std_msgs/msg/Header``, for the messages written into a bag."""
    sec, nanosec = ns_to_stamp(stamp_ns)
    return _Header(stamp=_Time(sec=sec, nanosec=nanosec), frame_id=frame_id)
