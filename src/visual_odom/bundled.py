"""What ships inside the package: the exercise's files and the demo sequence.

Found through the package, so an installed wheel has them as a checkout does.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent

EXERCISES = _PACKAGE / "exercises"
"""template.py (HAL), ros2_direct_template.py, reference.py, reference_ros2.py."""
REFERENCE = EXERCISES / "reference.py"
"""The HAL reference solution: what ``eval`` and ``demo`` run by default."""
DEMO_SEQUENCE = _PACKAGE / "data" / "kitti00_100f"
"""Frames 0–99 of KITTI odometry 00 with ground truth (attribution in its README.md)."""
