"""Rotations: the one rotation toolkit here, a few lines of numpy.

Quaternions are (x, y, z, w), as ROS messages and TUM files order them. A 3×3 rotation maps
vectors from a local frame into its parent frame; so does the ``R`` of a 4×4 pose ``[R|t]``.
Not viser's ``transforms``, which it was: importing them imports all of viser's server (0.17 s
of every student process's start, the HAL's messages being the only user there).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def rotation_from_quat_xyzw(quat_xyzw: Sequence[float]) -> np.ndarray:
    """3×3 rotation matrix of a quaternion (x, y, z, w); normalised first."""
    quat = np.asarray(quat_xyzw, np.float64)
    x, y, z, w = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_xyzw_from_rotation(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a 3×3 rotation matrix.

    Shepperd's method: the formula of the largest of w, x, y, z, whose square root is then well
    away from 0. KITTI prints 7 digits, so its matrices are not exactly orthonormal: normalising
    the quaternion makes it the rotation nearest to what was printed."""
    m = np.asarray(rotation, np.float64)[:3, :3]
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        quat = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 1e-300))
        quat = s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + m[1, 1] - m[0, 0] - m[2, 2], 1e-300))
        quat = (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + m[2, 2] - m[0, 0] - m[1, 1], 1e-300))
        quat = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s
    norm = math.sqrt(sum(v * v for v in quat))
    x, y, z, w = (float(v) / norm for v in quat)
    return (-x, -y, -z, -w) if w < 0 else (x, y, z, w)


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Axis times angle (radians, 0 to π) of a 3×3 rotation matrix."""
    x, y, z, w = quat_xyzw_from_rotation(rotation)
    vector = np.array([x, y, z])
    sine_half = float(np.linalg.norm(vector))
    if sine_half < 1e-12:  # no rotation to speak of: angle ≈ 2 sin(angle / 2)
        return 2.0 * vector
    return vector * (2.0 * math.atan2(sine_half, w) / sine_half)


def rotation_angle_rad(rotation: np.ndarray) -> float:
    """The angle (radians, 0 to π) of a 3×3 rotation matrix."""
    return float(np.linalg.norm(rotation_vector(rotation)))
