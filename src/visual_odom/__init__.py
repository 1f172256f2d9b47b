"""Runtime, web viewer, reference odometry and evaluation of the Visual 3D Odometry exercise.

Students import the exercise's HAL (``import WebGUI``, ``import Frequency``) or write a plain
rclpy node on the topics of ``visual_odom.bus.topics``; everything else is the ``visual-odom``
command. Importing this package loads nothing of ROS.
"""

from importlib.metadata import version

from .errors import VisualOdomError

__version__ = version("visual-odom")

__all__ = ["VisualOdomError", "__version__"]
