"""Rotations, on viser's ``transforms`` (already a dependency): the one rotation toolkit here.

Quaternions are (x, y, z, w), as ROS messages and TUM files order them. A 3×3 rotation maps
vectors from a local frame into its parent frame; so does the ``R`` of a 4×4 pose ``[R|t]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import viser.transforms as vtf


def _so3(rotation: np.ndarray) -> vtf.SO3:
    # KITTI prints 7 digits, so its matrices are not exactly orthonormal: normalising the
    # quaternion makes it the rotation nearest to what was printed.
    return vtf.SO3.from_matrix(np.asarray(rotation, np.float64)[:3, :3]).normalize()


def rotation_from_quat_xyzw(quat_xyzw: Sequence[float]) -> np.ndarray:
    """3×3 rotation matrix of a quaternion (x, y, z, w); normalised first."""
    quat = np.asarray(quat_xyzw, np.float64)
    matrix: np.ndarray = vtf.SO3.from_quaternion_xyzw(quat / np.linalg.norm(quat)).as_matrix()
    return matrix


def quat_xyzw_from_rotation(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a 3×3 rotation matrix."""
    x, y, z, w = (float(v) for v in _so3(rotation).as_quaternion_xyzw())
    return (-x, -y, -z, -w) if w < 0 else (x, y, z, w)


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Axis times angle (radians, 0 to π) of a 3×3 rotation matrix."""
    x, y, z, w = quat_xyzw_from_rotation(rotation)
    tangent: np.ndarray = vtf.SO3.from_quaternion_xyzw(np.array([x, y, z, w])).log()
    return tangent


def rotation_angle_rad(rotation: np.ndarray) -> float:
    """The angle (radians, 0 to π) of a 3×3 rotation matrix."""
    return float(np.linalg.norm(rotation_vector(rotation)))
