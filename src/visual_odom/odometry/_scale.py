"""Scale policies: the length, in metres, of each unit-length motion the odometry reports.

Monocular motion is known up to scale. A policy turns a ``MotionEstimate`` into metres; the
odometry never calls one (and never sees ground truth), the caller does::

    motion = odometry.process(image)
    pose = integrator.update(motion, policy.scale_m(motion))

- ``UnitScale``: every motion is 1 (the exercise text's baseline).
- ``GroundTruthScale``: the true distance between the two frames (the classroom standard).
- ``GroundPlaneScale``: metric scale from the road plane and the known camera height.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Literal, Protocol, get_args

import numpy as np
from numpy.typing import ArrayLike

from ..errors import OdometryError
from ._types import MotionEstimate

ScaleName = Literal["gt", "ground", "unit"]
"""The scale policies by the names the commands and solutions take (``--scale NAME``)."""
SCALE_NAMES: tuple[ScaleName, ...] = get_args(ScaleName)


class ScalePolicy(Protocol):
    """Gives each motion its length in metres."""

    def scale_m(self, motion: MotionEstimate) -> float:
        """Length of ``motion.direction`` in metres (0 when the motion is not valid)."""
        ...

    def reset(self) -> None:
        """Forget what earlier frames taught (when the odometry restarts)."""
        ...


class UnitScale:
    """Every valid motion is one unit long: the trajectory's scale is arbitrary."""

    def scale_m(self, motion: MotionEstimate) -> float:
        return 1.0 if motion.motion_estimate_valid else 0.0

    def reset(self) -> None:
        pass


class Positions(Protocol):
    """Camera positions by frame index: an N×3 array, a list of xyz, a dict frame → xyz."""

    def __getitem__(self, frame: int, /) -> ArrayLike: ...


class GroundTruthScale:
    """Scale from the true positions of the keyframe and the frame, which the caller holds.

    ``true_positions_m[i]``: xyz (metres, any fixed frame) of the camera at odometry frame
    ``i``; a list or dict the caller fills as ground truth arrives does as well as an array.
    """

    def __init__(self, true_positions_m: Positions) -> None:
        self.true_positions_m = true_positions_m

    def reset(self) -> None:
        pass

    def scale_m(self, motion: MotionEstimate) -> float:
        if not motion.motion_estimate_valid:
            return 0.0
        end = np.asarray(self.true_positions_m[motion.frame], np.float64)
        start = np.asarray(self.true_positions_m[motion.keyframe], np.float64)
        return float(np.linalg.norm(end - start))


@dataclass(frozen=True)
class GroundPlaneParams:
    """How the ground plane is found among the triangulated points (camera optical frame)."""

    camera_height_m: float
    """Height of the camera's optical centre above the road (KITTI: 1.65 m)."""
    camera_pitch_rad: float = 0.0
    """Downward tilt of the optical axis from the road plane (KITTI: ~0)."""
    min_depression_rad: float = float(np.radians(6.0))
    """Ground candidates are seen at least this far below the horizon: the lower image
    region, where road points are near enough to triangulate well."""
    max_tilt_rad: float = float(np.radians(3.0))
    """Plane hypotheses whose normal is farther than this from the expected one are rejected
    (road slope and vehicle pitching stay within a few degrees)."""
    inlier_ratio: float = 0.05
    """A point is on a plane when its distance to it is within this share of the plane's."""
    min_inliers: int = 10
    ransac_hypotheses: int = 100
    window: int = 5
    """Temporal filter: the median of the last ``window`` accepted measurements of the chain's
    unit in metres scales each motion; single frames with a bad plane fit thus do little harm."""
    max_jump: float = 0.3
    """A measurement more than this log-ratio away from the filtered one is an outlier."""

    def __post_init__(self) -> None:
        if not self.camera_height_m > 0:
            raise OdometryError(f"camera_height_m must be positive, not {self.camera_height_m}")
        if self.min_inliers < 3 or self.window < 1 or self.ransac_hypotheses < 1:
            raise OdometryError("min_inliers must be >= 3, window and ransac_hypotheses >= 1")


class GroundPlaneScale:
    """Metric scale from the road: camera height over the plane distance in baseline units.

    The inlier points of each motion are triangulated with a unit baseline in the keyframe's
    optical frame (y down). RANSAC fits a plane to those below the horizon whose normal stays
    close to the expected "down" direction; its distance ``d`` makes the baseline
    ``camera_height_m / d`` metres. The odometry's relative scale (each motion's length in
    units of the previous one) chains the motions in one unit, and each plane measures that
    unit in metres: a median over the last measurements gives it, and no lag follows when the
    car speeds up or slows down (a median of speeds lagged behind, 4 % short on KITTI 07).
    Until a first plane is found, motions have length 0.
    """

    def __init__(self, params: GroundPlaneParams, seed: int = 0) -> None:
        """``seed``: of the RANSAC sampling, so that a run can be repeated exactly."""
        self.params = params
        self.seed = seed
        # The road's downward normal in the camera's optical frame (y down, z forward).
        self._down = np.array([0.0, np.cos(params.camera_pitch_rad), np.sin(params.camera_pitch_rad)])
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._units: deque[float] = deque(maxlen=self.params.window)
        self._rejected = 0
        self._length = 1.0  # of the last valid motion, in the chain's unit
        self._frames = 0  # that motion spanned

    def scale_m(self, motion: MotionEstimate) -> float:
        if not motion.motion_estimate_valid:
            return 0.0
        # The motion's length in the chain's unit: the odometry's relative scale, or, without
        # one, the same speed per frame as the last motion.
        frames = motion.frame - motion.keyframe
        relative = motion.relative_scale
        if not np.isfinite(relative) or relative <= 0:
            relative = frames / self._frames if self._frames else 1.0
        self._length *= relative
        self._frames = frames
        if not 1e-3 < self._length < 1e3:  # keep the chain's unit near the motions' lengths
            self._units = deque((unit * self._length for unit in self._units), maxlen=self.params.window)
            self._length = 1.0
        distance = self.plane_distance(motion.points)
        if distance is not None:
            self._measure(self.params.camera_height_m / distance / self._length)
        return self._filtered_unit() * self._length if self._units else 0.0

    def _measure(self, unit: float) -> None:
        """One measurement of the chain's unit in metres, unless it is an outlier."""
        outlier = len(self._units) >= 3 and abs(np.log(unit / self._filtered_unit())) > self.params.max_jump
        self._rejected = self._rejected + 1 if outlier else 0
        if self._rejected > self.params.window:  # a lasting change, not a blip: follow it
            self._units.clear()
            self._rejected, outlier = 0, False
        if not outlier:
            self._units.append(unit)

    def _filtered_unit(self) -> float:
        return float(np.median(self._units))

    def plane_distance(self, points: np.ndarray) -> float | None:
        """Distance of the camera to the ground plane among ``points`` (N×3), None if unsure."""
        p = self.params
        ranges = np.linalg.norm(points, axis=1)
        ground = points[points @ self._down > np.sin(p.min_depression_rad) * ranges]
        if len(ground) < p.min_inliers:
            return None
        sample = ground[self._rng.integers(0, len(ground), (p.ransac_hypotheses, 3))]
        normals = np.cross(sample[:, 1] - sample[:, 0], sample[:, 2] - sample[:, 0])
        norms = np.linalg.norm(normals, axis=1)
        valid = norms > 1e-12
        normals = normals[valid] / norms[valid, None]
        normals *= np.sign(normals @ self._down)[:, None]
        upright = normals @ self._down > np.cos(p.max_tilt_rad)
        if not np.any(upright):
            return None
        normals = normals[upright]
        offsets = np.sum(normals * sample[valid][upright][:, 0], axis=1)
        inliers = np.abs(ground @ normals.T - offsets) < p.inlier_ratio * offsets
        best = int(np.argmax(inliers.sum(axis=0)))
        on_plane = ground[inliers[:, best]]
        if len(on_plane) < p.min_inliers:
            return None
        # Least-squares plane through the inliers; keep it only if it is still upright.
        centre = on_plane.mean(axis=0)
        normal = np.linalg.svd(on_plane - centre)[2][2]
        normal *= np.sign(normal @ self._down)
        if normal @ self._down <= np.cos(p.max_tilt_rad):
            return None
        return float(normal @ centre)


def scale_policy(
    name: ScaleName, *, true_positions_m: Positions | None = None, ground: GroundPlaneParams | None = None
) -> ScalePolicy:
    """The policy called ``name``: ``gt`` needs the positions the caller fills as truth arrives."""
    if name == "gt":
        if true_positions_m is None:
            raise OdometryError("scale gt needs the true positions: give true_positions_m")
        return GroundTruthScale(true_positions_m)
    if name == "ground":
        if ground is None:
            raise OdometryError("scale ground needs the camera's height: give ground=GroundPlaneParams(...)")
        return GroundPlaneScale(ground)
    return UnitScale()
