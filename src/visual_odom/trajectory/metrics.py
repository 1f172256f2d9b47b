"""Trajectory metrics: pure functions of two associated trajectories (no settings, no I/O).

A trajectory is either N×3 positions (metres) or N×4×4 poses; both trajectories of a call are in
the same world frame (here: the optical frame of camera 0 at frame 0) and row ``i`` of one is the
same instant as row ``i`` of the other. Poses map points from the camera at that instant into the
world frame (the KITTI ``poses.txt`` convention). The first argument is always the estimate, the
second the ground truth; alignment moves the estimate onto the ground truth.

Relative errors follow the KITTI odometry devkit: a segment starts every ``step_frames`` frames
and ends at the first frame whose ground-truth path distance exceeds the segment length; its
error is the relative pose error ``inv(true_i⁻¹ true_j) · (est_i⁻¹ est_j)``, divided by the
nominal segment length, and the result is the mean over all segments of all lengths.
When either trajectory carries positions only, its orientation is unknown: the translation error
then compares displacements in the shared world frame (the devkit formula with the estimate's
orientation at the segment start taken to be the true one, so heading drift accumulated before
the segment counts as translation error), and the rotation error is NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..geometry import rotation_angle_rad

KITTI_SHORT_SEGMENTS_M: tuple[float, ...] = (25.0, 50.0, 100.0, 200.0)
"""Segment lengths for our 70–216 m sequences (the devkit's 100–800 m exceed them)."""
KITTI_STEP_FRAMES = 10
"""The devkit starts a segment every 10 frames."""


class MetricUndefined(ValueError):
    """The trajectories are valid but do not determine this metric (too few or collinear points)."""


class Alignment(NamedTuple):
    """``true ≈ scale · rotation · estimated + translation`` (Umeyama, least squares)."""

    rotation: np.ndarray
    translation: np.ndarray
    scale: float

    def apply(self, positions: np.ndarray) -> np.ndarray:
        """Move N×3 positions of the estimate into the ground-truth frame."""
        moved: np.ndarray = self.scale * positions @ self.rotation.T + self.translation
        return moved


class SegmentError(NamedTuple):
    """Relative error over one devkit segment ``first`` → ``last`` (frame indices)."""

    first: int
    last: int
    length_m: float
    translation_m: float
    rotation_rad: float
    """NaN when either trajectory carries positions only."""


def positions_of(trajectory: np.ndarray) -> np.ndarray:
    """N×3 positions of an N×3 or N×4×4 trajectory."""
    array = np.asarray(trajectory, dtype=np.float64)
    if array.ndim == 2 and array.shape[1] == 3:
        return array
    if array.ndim == 3 and array.shape[1:] in ((4, 4), (3, 4)):
        return array[:, :3, 3]
    raise ValueError(f"a trajectory is N×3 positions or N×4×4 poses, not {array.shape}")


def _has_orientation(trajectory: np.ndarray) -> bool:
    return np.asarray(trajectory).ndim == 3


def _check_pair(estimated: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est, ref = positions_of(estimated), positions_of(true)
    if len(est) != len(ref):
        raise ValueError(f"trajectories differ in length ({len(est)} vs {len(ref)}): associate first")
    if len(est) < 3:
        raise MetricUndefined("trajectories need at least 3 positions to be aligned")
    return est, ref


def umeyama_alignment(estimated: np.ndarray, true: np.ndarray, with_scale: bool) -> Alignment:
    """Least-squares Sim(3) (or SE(3) when ``with_scale`` is False) moving estimate onto truth."""
    est, ref = _check_pair(estimated, true)
    mean_est, mean_ref = est.mean(axis=0), ref.mean(axis=0)
    centred_est, centred_ref = est - mean_est, ref - mean_ref
    covariance = centred_ref.T @ centred_est / len(est)
    u, d, vt = np.linalg.svd(covariance)
    if np.count_nonzero(d > np.finfo(np.float64).eps) < 2:
        raise MetricUndefined("the estimated positions are (nearly) collinear: they cannot be aligned")
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    variance = float(np.sum(centred_est**2)) / len(est)
    scale = float(np.trace(np.diag(d) @ sign)) / variance if with_scale else 1.0
    return Alignment(rotation, mean_ref - scale * rotation @ mean_est, scale)


def _ate_rmse(estimated: np.ndarray, true: np.ndarray, with_scale: bool) -> float:
    est, ref = _check_pair(estimated, true)
    aligned = umeyama_alignment(est, ref, with_scale).apply(est)
    return float(np.sqrt(np.mean(np.sum((aligned - ref) ** 2, axis=1))))


def ate_sim3_rmse_m(estimated: np.ndarray, true: np.ndarray) -> float:
    """Absolute trajectory error after the best rotation, translation and scale (metres, RMSE)."""
    return _ate_rmse(estimated, true, with_scale=True)


def ate_se3_rmse_m(estimated: np.ndarray, true: np.ndarray) -> float:
    """Absolute trajectory error after the best rotation and translation only (metres, RMSE)."""
    return _ate_rmse(estimated, true, with_scale=False)


def path_length_m(trajectory: np.ndarray) -> float:
    """Sum of the distances between consecutive positions."""
    return float(np.sum(np.linalg.norm(np.diff(positions_of(trajectory), axis=0), axis=1)))


def scale_ratio(estimated: np.ndarray, true: np.ndarray) -> float:
    """Estimated path length over true path length (1 for a correctly scaled estimate)."""
    true_length = path_length_m(true)
    if true_length == 0.0:
        raise MetricUndefined("the true trajectory does not move: no scale ratio")
    return path_length_m(estimated) / true_length


def _inverse_pose(pose: np.ndarray) -> np.ndarray:
    """Rigid inverse ``[Rᵀ | -Rᵀt]``, as evo takes it (KITTI's 7-digit rotations are not exactly
    orthonormal, so a general matrix inverse differs slightly)."""
    inverse = np.eye(4)
    inverse[:3, :3] = pose[:3, :3].T
    inverse[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    return inverse


def _segment_error(estimated: np.ndarray, true: np.ndarray, first: int, last: int) -> tuple[float, float]:
    if not (_has_orientation(estimated) and _has_orientation(true)):
        est, ref = positions_of(estimated), positions_of(true)
        error = (est[last] - est[first]) - (ref[last] - ref[first])
        return float(np.linalg.norm(error)), float("nan")
    true_delta = _inverse_pose(true[first]) @ true[last]
    est_delta = _inverse_pose(estimated[first]) @ estimated[last]
    error = _inverse_pose(true_delta) @ est_delta
    return float(np.linalg.norm(error[:3, 3])), rotation_angle_rad(error[:3, :3])


def _as_4x4(trajectory: np.ndarray) -> np.ndarray:
    array = np.asarray(trajectory, dtype=np.float64)
    if array.ndim == 3 and array.shape[1:] == (3, 4):
        bottom = np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(array), 1, 4))
        return np.concatenate([array, bottom], axis=1)
    return array


def segment_errors(
    estimated: np.ndarray,
    true: np.ndarray,
    lengths_m: Sequence[float] = KITTI_SHORT_SEGMENTS_M,
    step_frames: int = KITTI_STEP_FRAMES,
) -> list[SegmentError]:
    """Every devkit segment of every length; lengths longer than the drive yield none."""
    est, ref = _as_4x4(estimated), _as_4x4(true)
    _check_pair(est, ref)
    distances = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions_of(ref), axis=0), axis=1))])
    segments = []
    for first in range(0, len(distances), step_frames):
        for length in lengths_m:
            beyond = np.flatnonzero(distances[first:] > distances[first] + length)
            if beyond.size == 0:
                continue
            last = first + int(beyond[0])
            translation, rotation = _segment_error(est, ref, first, last)
            segments.append(SegmentError(first, last, float(length), translation, rotation))
    return segments


def _mean_per_metre(
    estimated: np.ndarray, true: np.ndarray, lengths_m: Sequence[float], step_frames: int, error: str
) -> float:
    """Mean over all segments of one error field per metre of segment; NaN when none fits."""
    segments = segment_errors(estimated, true, lengths_m, step_frames)
    if not segments:
        return float("nan")
    return float(np.mean([getattr(s, error) / s.length_m for s in segments]))


def rpe_trans_pct(
    estimated: np.ndarray,
    true: np.ndarray,
    lengths_m: Sequence[float] = KITTI_SHORT_SEGMENTS_M,
    step_frames: int = KITTI_STEP_FRAMES,
) -> float:
    """Mean translation drift per segment length, percent; NaN when no segment fits."""
    return 100.0 * _mean_per_metre(estimated, true, lengths_m, step_frames, "translation_m")


def rpe_rot_deg_per_100m(
    estimated: np.ndarray,
    true: np.ndarray,
    lengths_m: Sequence[float] = KITTI_SHORT_SEGMENTS_M,
    step_frames: int = KITTI_STEP_FRAMES,
) -> float:
    """Mean rotation drift per segment length, degrees per 100 m; NaN for positions only."""
    return 100.0 * float(np.degrees(_mean_per_metre(estimated, true, lengths_m, step_frames, "rotation_rad")))
