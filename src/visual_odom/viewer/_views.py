"""Camera placements for the page's view buttons (fit all, top view) and the follow camera.

Pure geometry in the display frame (z up): which position and look-at point show a set of
points whole in a camera of a given field of view and aspect.
"""

from __future__ import annotations

import numpy as np
import viser.transforms as vtf

FIT_MARGIN = 1.15
"""Distance beyond the tightest fit, so the points do not touch the edges."""
TOP_DIRECTION = np.array([1e-3, 0.0, -1.0]) / np.linalg.norm([1e-3, 0.0, -1.0])
"""Top view: looking down the display z, tilted a hair forward so that +x (forward) is up on
screen (straight down, the z-up orbit camera has no defined roll)."""
MIN_RADIUS_M = 5.0
"""Smallest sphere framed: a view of a single point still shows some grid around it."""


def bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre of the axis-aligned box of ``points`` (N×3) and the radius that holds them all."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(3), MIN_RADIUS_M
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    radius = float(np.max(np.linalg.norm(points - centre, axis=1)))
    return centre, max(radius, MIN_RADIUS_M)


def fit_distance(radius: float, fov_y: float, aspect: float, margin: float = FIT_MARGIN) -> float:
    """How far a camera (vertical field of view ``fov_y`` radians, width/height ``aspect``) must
    be from the centre of a sphere of ``radius`` to see it whole."""
    half_y = fov_y / 2.0
    half_x = float(np.arctan(np.tan(half_y) * aspect))
    return margin * radius / float(np.sin(min(half_y, half_x)))


def fit_camera(
    points: np.ndarray, direction: np.ndarray, fov_y: float, aspect: float
) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) of a camera looking along ``direction`` that frames all ``points``."""
    centre, radius = bounding_sphere(points)
    unit = np.asarray(direction, dtype=np.float64)
    unit = unit / np.linalg.norm(unit)
    return centre - unit * fit_distance(radius, fov_y, aspect), centre


def in_view(
    points: np.ndarray, position: np.ndarray, wxyz: np.ndarray, fov_y: float, aspect: float
) -> np.ndarray:
    """Per point, whether a camera at ``position`` with orientation ``wxyz`` (viser's camera:
    optical frame, +z forward, +y down) and that field of view sees it (in front, inside the frame)."""
    local = vtf.SO3(np.asarray(wxyz, dtype=np.float64)).inverse().apply(np.asarray(points) - position)
    z = local[:, 2]
    tan_y = np.tan(fov_y / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_ok = np.abs(local[:, 0] / z) <= tan_y * aspect
        y_ok = np.abs(local[:, 1] / z) <= tan_y
    result: np.ndarray = (z > 0) & x_ok & y_ok
    return result
