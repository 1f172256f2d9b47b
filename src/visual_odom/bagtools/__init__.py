"""The project's own ROS 2 bag tools (there is no ``ros2`` CLI): read, describe, convert KITTI."""

from .info import format_info
from .kitti import kitti_to_bag
from .reader import BagReader, BagTopic

__all__ = ["BagReader", "BagTopic", "format_info", "kitti_to_bag"]
