"""The viewer's display frame, and the one mapping into it from the ground-truth convention.

Ground truth and estimates are positions in camera 0's optical frame at frame 0
(``x`` right, ``y`` down, ``z`` forward, metres; ``topics.WORLD_FRAME_ID``). The 3D scene is
drawn in the **display frame**: the same origin and scale, turned so that ``z`` is up, as
REP 103 names a body frame:

======== ==================== ==================
display  meaning              optical axis
======== ==================== ==================
``+x``   forward              ``+z``
``+y``   left                 ``-x``
``+z``   up                   ``-y``
======== ==================== ==================

Both trajectories go through :func:`optical_to_display`, so a correct estimate lies on the
ground truth. The grid is the display ``xy`` plane through the first camera centre.
"""

from __future__ import annotations

import numpy as np
import viser.transforms as vtf

R_DISPLAY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], dtype=np.float64)
"""Rotation taking optical-frame vectors (x right, y down, z forward) to the display frame."""

SO3_DISPLAY_FROM_OPTICAL = vtf.SO3.from_matrix(R_DISPLAY_FROM_OPTICAL)
"""The same rotation as a viser quaternion (wxyz)."""


def optical_to_display(points: np.ndarray) -> np.ndarray:
    """Positions ``(..., 3)`` in the optical world frame -> the same positions in the display frame."""
    return np.asarray(points, dtype=np.float64) @ R_DISPLAY_FROM_OPTICAL.T


def camera_wxyz_in_display(quat_xyzw: tuple[float, float, float, float]) -> np.ndarray:
    """Orientation of a camera in the display frame, as viser wxyz.

    ``quat_xyzw`` is the ground-truth orientation: rotation to the optical world frame from the
    camera's optical frame. Viser frustums use the same optical convention locally, so the
    result can be given to a frustum as is.
    """
    r_world_camera = vtf.SO3.from_quaternion_xyzw(np.asarray(quat_xyzw, dtype=np.float64))
    return (SO3_DISPLAY_FROM_OPTICAL @ r_world_camera).wxyz


def similarity_in_display(
    scale: float, rotation: np.ndarray, translation: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """A similarity ``p -> s R p + t`` between optical-frame positions, expressed in the display frame.

    Returns ``(s, wxyz, t)`` for viser nodes whose points are already in the display frame.
    """
    m = R_DISPLAY_FROM_OPTICAL
    rotation_display = m @ np.asarray(rotation, dtype=np.float64) @ m.T
    return (
        float(scale),
        vtf.SO3.from_matrix(rotation_display).wxyz,
        m @ np.asarray(translation, dtype=np.float64),
    )
