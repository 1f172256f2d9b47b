"""Refining a two-view motion on the tracks' map: a motion-only bundle adjustment.

The essential matrix relates a frame to the keyframe alone, so every motion starts afresh and
its errors add up from keyframe to keyframe. A track followed over several keyframes was also
seen from the keyframe where it was first detected; the ray from there and the ray from the
current keyframe triangulate it over that longer baseline (the map, in the odometry's own
frame and unit). The refinement moves the two-view pose a few Gauss-Newton steps to minimise

- the reprojection error of every track so triangulated (this ties the motion to the earlier
  ones, and gives its length in the map's unit), and
- the Sampson distance to its epipolar line of every other inlier track (what the essential
  matrix fitted),

each track counted once, each kind weighted by the inverse of its robust σ at the two-view
pose (so that neither wins by its count or its unit), residuals beyond 3σ left out.

Measured on the README table's runs (gt scale, ATE Sim(3), Shi-Tomasi / FAST): KITTI 00
(300 frames) 0.156 / 0.149 m without, 0.107 / 0.097 m with it; KITTI 07 (160 frames)
0.050 / 0.040 m and 0.046 / 0.048 m. ~0.6 ms a frame. Counting the mapped tracks' epipolar
distances as well (twice) gave 0.118 / 0.105 and 0.054 / 0.040 m (with the old backward check).
A full sliding-window bundle adjustment (poses and points of the last 5-10 keyframes, scipy,
offline) did less: 00 0.125-0.131 m, 07 0.049 / 0.034 m, at tens of ms a frame.
"""

from __future__ import annotations

import cv2
import numpy as np

_MAD_TO_SIGMA = 1.4826
"""σ of a normal distribution over its median absolute value."""
_GATE_SIGMAS = 3.0
"""Outlier gate, in σ of each kind of residual."""
_ITERATIONS = 2
"""Gauss-Newton steps from the two-view pose: a third changed no figure of the README table
by more than 0.001 m."""


def rays(normalized: np.ndarray) -> np.ndarray:
    """N×3 rays ``[x, y, 1]`` through N×2 normalized image points."""
    return np.column_stack([normalized, np.ones(len(normalized))])


def triangulate_midpoints(
    centre_a: np.ndarray, ray_a: np.ndarray, centre_b: np.ndarray, ray_b: np.ndarray, min_angle: float
) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints of the closest approach of the rays ``centre + s·ray`` (N×3 each, one frame),
    and where they are valid: both in front, and the rays at least ``min_angle`` (rad) apart."""
    offset = centre_a - centre_b
    aa, ab, bb = (ray_a * ray_a).sum(1), (ray_a * ray_b).sum(1), (ray_b * ray_b).sum(1)
    ad, bd = (ray_a * offset).sum(1), (ray_b * offset).sum(1)
    det = aa * bb - ab * ab
    with np.errstate(invalid="ignore", divide="ignore"):
        along_a = (ab * bd - bb * ad) / det
        along_b = (aa * bd - ab * ad) / det
        valid = (det > np.sin(min_angle) ** 2 * aa * bb) & (along_a > 0) & (along_b > 0)
    points = (centre_a + along_a[:, None] * ray_a + centre_b + along_b[:, None] * ray_b) / 2
    return points, valid


def refine_pose(
    rotation: np.ndarray,
    translation: np.ndarray,
    *,
    keyframe_rays: np.ndarray,
    current_rays: np.ndarray,
    mapped: np.ndarray,
    points: np.ndarray,
    min_points: int,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The pose (rotation, translation of this camera in the keyframe's optical frame, the
    translation in the map's unit) refined from the two-view one; None with too few map points.

    ``keyframe_rays``/``current_rays``: N×3 rays of the inlier tracks; ``mapped``: boolean mask
    of the tracks with a map point, ``points`` (M×3, keyframe optical frame); each track counts
    once: by its reprojection error if it has a point, by its epipolar distance if not.
    Residuals beyond ``_GATE_SIGMAS`` robust σ of their kind (at the two-view pose) are
    outliers; fewer than ``min_points`` map points left: None.
    """
    seen = current_rays[mapped, :2]
    keyframe_rays, current_rays = keyframe_rays[~mapped], current_rays[~mapped]
    weights = gates = np.zeros(2)
    for iteration in range(_ITERATIONS):
        epipolar, epipolar_jacobian = _epipolar(rotation, translation, keyframe_rays, current_rays)
        camera = (points - translation) @ rotation  # the points in this camera: Rᵀ(p - t)
        in_front = camera[:, 2] > 0
        if np.count_nonzero(in_front) < min_points:
            return None
        depth = np.where(in_front, camera[:, 2], 1.0)
        projected = camera[:, :2] / depth[:, None]
        reprojection = projected - seen
        if iteration == 0:
            sigmas = _MAD_TO_SIGMA * np.array([
                np.median(np.abs(epipolar)) if len(epipolar) else 1.0,
                np.median(np.abs(reprojection[in_front])),
            ]) + 1e-12  # fmt: skip
            weights, gates = 1.0 / sigmas, _GATE_SIGMAS * sigmas
        good_epipolar = np.abs(epipolar) < gates[0]
        good_map = in_front & (np.linalg.norm(reprojection, axis=1) < gates[1])
        if np.count_nonzero(good_map) < min_points:
            return None
        jacobian = np.vstack([
            weights[0] * epipolar_jacobian[good_epipolar],
            weights[1] * _projection_jacobian(rotation, projected[good_map], depth[good_map]),
        ])  # fmt: skip
        residual = np.concatenate(
            [weights[0] * epipolar[good_epipolar], weights[1] * reprojection[good_map].ravel()]
        )
        try:
            step = np.linalg.solve(jacobian.T @ jacobian, -jacobian.T @ residual)
        except np.linalg.LinAlgError:
            return None
        rotation = rotation @ cv2.Rodrigues(step[:3])[0]
        translation = translation + step[3:]
    return rotation, translation


def _epipolar(
    rotation: np.ndarray, translation: np.ndarray, keyframe_rays: np.ndarray, current_rays: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sampson distances (normalized image units) of the keyframe rays a and current rays b to
    their epipolar lines (e = aᵀ[t]ₓRb over the lines' norm), and their N×6 derivatives in
    (ω, t), R·exp(ω), the norm held constant."""
    rotated = current_rays @ rotation.T
    normal = keyframe_rays @ _skew(translation)  # a × t
    line_current, line_keyframe = normal @ rotation, rotated @ _skew(translation).T  # Rᵀ(a × t), t × Rb
    norm = np.sqrt((line_current[:, :2] ** 2).sum(1) + (line_keyframe[:, :2] ** 2).sum(1))
    distances = (rotated * normal).sum(1) / norm
    jacobian = np.hstack([_cross(current_rays, line_current), _cross(rotated, keyframe_rays)]) / norm[:, None]
    return distances, jacobian


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of N×3 arrays (``np.cross`` without its axis handling)."""
    return np.column_stack([
        a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
        a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
        a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
    ])  # fmt: skip


def _projection_jacobian(rotation: np.ndarray, projected: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """2M×6 derivatives of the projections (u, v interleaved, as ``ravel`` orders them) of
    points at ``projected``/``depth`` in this camera in (ω, t), R·exp(ω)."""
    x, y = projected[:, 0], projected[:, 1]
    inverse_depth = (1.0 / depth)[:, None]
    jacobian = np.empty((len(x), 2, 6))
    jacobian[:, 0, 0], jacobian[:, 0, 1], jacobian[:, 0, 2] = x * y, -(1 + x**2), y
    jacobian[:, 1, 0], jacobian[:, 1, 1], jacobian[:, 1, 2] = 1 + y**2, -x * y, -x
    jacobian[:, 0, 3:] = -inverse_depth * (rotation[:, 0] - x[:, None] * rotation[:, 2])
    jacobian[:, 1, 3:] = -inverse_depth * (rotation[:, 1] - y[:, None] * rotation[:, 2])
    return jacobian.reshape(-1, 6)


def _skew(vector: np.ndarray) -> np.ndarray:
    """[v]ₓ: ``_skew(v) @ w == np.cross(v, w)``."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
