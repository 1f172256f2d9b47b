"""C++ exercises: the HAL (``WebGUI.hpp``, ``Frequency.hpp``) and an rclcpp subset over rcl, and
the build of a student's ``.cpp`` file (cached by content)."""

from ._build import Build, build_student, cache_dir, is_cpp

__all__ = ["Build", "build_student", "cache_dir", "is_cpp"]
