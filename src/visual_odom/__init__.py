"""Runtime, web viewer, reference odometry and evaluation of the Visual 3D Odometry exercise.

Students import the exercise's HAL (``import WebGUI``, ``import Frequency``) or write a plain
rclpy node on the topics of ``visual_odom.bus.topics``; everything else is the ``visual-odom``
command. Importing this package loads nothing of ROS.
"""

from .errors import VisualOdomError

__all__ = ["VisualOdomError", "__version__"]


def __getattr__(name: str) -> str:
    """``__version__``, looked up when asked for: ``importlib.metadata`` took 27 ms of every
    process's start (each student's among them)."""
    if name == "__version__":
        from importlib.metadata import version

        return version("visual-odom")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
