"""Small value types shared by every module: frames, stamped positions, camera intrinsics.

Frames: the camera optical frame is x right, y down, z forward (metres).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Frame(NamedTuple):
    """One input image, as every source yields it."""

    number: int
    """0-based position in the source (restarts at 0 when the source restarts)."""
    stamp_ns: int
    """Header stamp of the frame, nanoseconds."""
    image: np.ndarray
    """H×W×3 BGR uint8 (mono sources converted), never rescaled."""


class StampedPose(NamedTuple):
    """A 3D position at a frame stamp, in the optical frame of camera 0 at frame 0."""

    stamp_ns: int
    xyz: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


class CameraIntrinsics(NamedTuple):
    """Pinhole intrinsics of the camera that took the frames (pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 0
    height: int = 0

    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def stamp_to_ns(sec: int, nanosec: int) -> int:
    return int(sec) * 1_000_000_000 + int(nanosec)


def ns_to_stamp(stamp_ns: int) -> tuple[int, int]:
    return divmod(int(stamp_ns), 1_000_000_000)
