"""The reference odometry as a ROS 2 node, after viso2_ros's ``mono_odometer``.

``OdometerNode`` is the node; ``parameter_overrides_from`` turns ``visual-odom odometer``'s
flags into its parameters (see ``_node.py`` for topics, services and frames).
"""

from ._node import INFO, INFO_KEYS, ODOMETRY, POSE, RESET_SERVICE, OdometerNode
from ._parameters import NODE_NAME, PARAMETERS, PROG, build_parser, parameter_overrides_from

__all__ = [
    "INFO",
    "INFO_KEYS",
    "NODE_NAME",
    "ODOMETRY",
    "PARAMETERS",
    "POSE",
    "PROG",
    "RESET_SERVICE",
    "OdometerNode",
    "build_parser",
    "parameter_overrides_from",
]
