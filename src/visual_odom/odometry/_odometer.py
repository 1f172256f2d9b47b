"""The reference monocular odometry: images and a camera matrix in, relative motions out.

It never sees ground truth and knows nothing of the data set: its thresholds are in pixels of
the images it is given (``OdometryParams``).

Per frame: track the corners alive since the previous frame (pyramidal LK with a
forward-backward check). If the tracks barely moved since the keyframe, skip the frame: that
parallax cannot tell translation from noise. Otherwise estimate the essential matrix between
keyframe and frame, recover the pose, refine it on the tracks triangulated since they were
first seen (``_refine.py``), keep the inlier tracks, make the frame the keyframe and top its
corners up where buckets emptied. Tracks thus live across keyframes; corners are only added at
keyframes, where a new corner's keyframe position is the position it was found at.

The odometry keeps its own chain of keyframe poses (camera 0's optical frame, in the unit of
its first motion, restarted when it gets lost): where each corner was first seen is recorded
in it. The relative scale it reports stays the depth ratio of the tracks both motions
triangulated (the ground-plane scale's input, as tested); the chain takes the refined length.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from ..errors import OdometryError
from ..types import CameraIntrinsics
from ._features import Tracks, detect_corners, track_corners
from ._motion import estimate_motion, normalize
from ._refine import rays, refine_pose, triangulate_midpoints
from ._types import MotionEstimate, OdometryParams


def to_gray(image: np.ndarray) -> np.ndarray:
    """The H×W uint8 gray image of an H×W gray or H×W×3 BGR uint8 image."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        kind = image.dtype if isinstance(image, np.ndarray) else type(image).__name__
        raise OdometryError(f"the odometry takes uint8 images, not {kind}: convert the image to 8 bits")
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim != 2 or min(image.shape) < 1:
        raise OdometryError(f"the odometry takes H×W gray or H×W×3 BGR images, not shape {image.shape}")
    return np.ascontiguousarray(image)


def camera_matrix_of(camera: CameraIntrinsics | np.ndarray) -> np.ndarray:
    """A checked 3×3 pinhole matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
    matrix = camera.matrix if isinstance(camera, CameraIntrinsics) else np.asarray(camera, np.float64)
    if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
        raise OdometryError(f"the camera matrix must be a finite 3×3 matrix, not shape {matrix.shape}")
    if (
        matrix[0, 0] <= 0
        or matrix[1, 1] <= 0
        or matrix[0, 1] != 0
        or not np.array_equal(matrix[2], [0, 0, 1])
    ):
        raise OdometryError("the camera matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    return matrix


class MotionTracker:
    """Frame-by-frame monocular visual odometry: relative motions up to scale, with diagnostics.

    ``camera``: intrinsics (or the 3×3 matrix K) of the undistorted images it will be given.
    """

    def __init__(self, camera: CameraIntrinsics | np.ndarray, params: OdometryParams | None = None) -> None:
        self.camera_matrix = camera_matrix_of(camera)
        self.params = params or OdometryParams()
        self._focal = float(np.sqrt(self.camera_matrix[0, 0] * self.camera_matrix[1, 1]))
        self.reset()

    def reset(self) -> None:
        """Forget every frame: the next one is frame 0."""
        self._frame = -1
        self._keyframe = -1
        self._previous: np.ndarray | None = None
        self._tracks = Tracks.empty()
        self._detected = 0
        self._pose, self._length = np.eye(4), 1.0

    def process(self, image: np.ndarray) -> MotionEstimate:
        """Motion of this image's camera since the keyframe (H×W gray or H×W×3 BGR uint8)."""
        start = time.perf_counter()
        gray = to_gray(image)
        if self._previous is not None and gray.shape != self._previous.shape:
            raise OdometryError(
                f"the image size changed from {self._previous.shape[::-1]} to {gray.shape[::-1]}: "
                "reset the odometry between sources"
            )
        self._frame += 1
        previous, self._previous = self._previous, gray

        if previous is None or not self._tracks.size:
            # Nothing to follow (first frame, or no corners since the VO got lost): start here.
            started = self._start_keyframe(gray)
            return self._no_motion(start, 0, 0, keyframe_changed=started, got_lost=not started)
        tracks = track_corners(previous, gray, self._tracks, self.params)
        if tracks.size < self.params.min_tracks:
            return self._no_motion(start, tracks.size, 0, self._start_keyframe(gray), got_lost=True)
        self._tracks = tracks
        parallax = float(np.median(np.linalg.norm(tracks.latest - tracks.keyframe, axis=1)))
        if parallax < self.params.motion_threshold:
            return self._no_motion(start, tracks.size, 0, keyframe_changed=False, got_lost=False)
        motion = estimate_motion(
            normalize(tracks.keyframe, self.camera_matrix),
            normalize(tracks.latest, self.camera_matrix),
            self._focal,
            self.params,
        )
        inliers = 0 if motion is None else int(np.count_nonzero(motion.inliers))
        if motion is None or inliers < self.params.min_inliers:
            return self._no_motion(start, tracks.size, inliers, self._start_keyframe(gray), got_lost=True)

        keyframe, self._keyframe = self._keyframe, self._frame
        kept = tracks.select(motion.inliers)
        relative_scale = _relative_scale(kept.structure, motion.points, self.params)
        rotation, direction = motion.rotation, motion.direction
        # This motion in the chain's unit: the depth ratio, or the previous length without one.
        length = self._length * (relative_scale if np.isfinite(relative_scale) else 1.0)
        refined = None
        if self.params.map_refinement:
            refined = self._refine_on_map(kept, rotation, length * direction)
        if refined is not None and np.linalg.norm(refined[1]) > 0:
            rotation, translation = refined
            length = float(np.linalg.norm(translation))
            direction = translation / length
        self._pose, self._length = self._pose @ _transform(rotation, length * direction), length
        # The inliers, triangulated by this motion, in the new keyframe's frame (x = Rᵀ(p - c)).
        structure = np.where(
            motion.points[:, 2:] > 0, (motion.points - motion.direction) @ motion.rotation, np.nan
        )
        self._tracks = kept._replace(keyframe=kept.latest, structure=structure)
        if self._tracks.size < self.params.redetect_ratio * self._detected:
            self._add_corners(gray)
        return MotionEstimate(
            frame=self._frame,
            keyframe=keyframe,
            rotation=rotation,
            direction=direction,
            points=motion.points,
            relative_scale=relative_scale,
            num_matches=tracks.size,
            num_inliers=inliers,
            runtime_ms=(time.perf_counter() - start) * 1e3,
            keyframe_changed=True,
            motion_estimate_valid=True,
            got_lost=False,
        )

    def _refine_on_map(
        self, tracks: Tracks, rotation: np.ndarray, translation: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The two-view motion refined on the ``tracks`` (inliers) triangulated from where they
        were first seen and from the keyframe; None when too few could be."""
        keyframe_rays = rays(normalize(tracks.keyframe, self.camera_matrix))
        centre, orientation = self._pose[:3, 3], self._pose[:3, :3]
        points, mapped = triangulate_midpoints(
            tracks.anchor_centre, tracks.anchor_ray, centre, keyframe_rays @ orientation.T,
            1.0 / self.params.max_depth,
        )  # fmt: skip
        if np.count_nonzero(mapped) < self.params.min_inliers:
            return None
        return refine_pose(
            rotation,
            translation,
            keyframe_rays=keyframe_rays,
            current_rays=rays(normalize(tracks.latest, self.camera_matrix)),
            mapped=mapped,
            points=(points[mapped] - centre) @ orientation,
            min_points=self.params.min_inliers,
        )

    def _no_motion(
        self, start: float, matches: int, inliers: int, keyframe_changed: bool, got_lost: bool
    ) -> MotionEstimate:
        """The estimate of a frame without motion (skipped, lost, or the first)."""
        return MotionEstimate(
            frame=self._frame,
            keyframe=self._keyframe,
            rotation=np.eye(3),
            direction=np.zeros(3),
            points=np.empty((0, 3)),
            relative_scale=float("nan"),
            num_matches=matches,
            num_inliers=inliers,
            runtime_ms=(time.perf_counter() - start) * 1e3,
            keyframe_changed=keyframe_changed,
            motion_estimate_valid=False,
            got_lost=got_lost,
        )

    def _start_keyframe(self, gray: np.ndarray) -> bool:
        """Make this frame the keyframe with fresh corners; False if it has too few to track."""
        self._tracks = Tracks.empty()
        self._pose, self._length = np.eye(4), 1.0  # a fresh start of the odometry's own frame
        self._add_corners(gray)
        if self._tracks.size < self.params.min_tracks:
            self._tracks = Tracks.empty()
            return False
        self._keyframe = self._frame
        return True

    def _add_corners(self, gray: np.ndarray) -> None:
        corners = detect_corners(gray, self._tracks.latest, self.params)
        seen_along = rays(normalize(corners, self.camera_matrix)) @ self._pose[:3, :3].T
        self._tracks = self._tracks.added(corners, self._pose[:3, 3], seen_along)
        self._detected = self._tracks.size


def _relative_scale(before: np.ndarray, now: np.ndarray, params: OdometryParams) -> float:
    """Length of this motion in units of the previous one, from the tracks both triangulated.

    ``before``: the tracks' points as the previous motion triangulated them (keyframe frame,
    its units; NaN where it did not); ``now``: the same tracks triangulated by this motion.
    NaN with fewer than ``min_inliers`` tracks in common. Depth ratios of a far point are
    noise, so only points within ``max_depth`` baselines of both motions count.
    """
    depth_before, depth_now = before[:, 2], now[:, 2]
    with np.errstate(invalid="ignore"):
        common = (
            (depth_before > 0)
            & (depth_now > 0)
            & (depth_before < params.max_depth)
            & (depth_now < params.max_depth)
        )
    if np.count_nonzero(common) < params.min_inliers:
        return float("nan")
    return float(np.exp(np.median(np.log(depth_before[common] / depth_now[common]))))


def _transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The 4×4 ``[R|t]``."""
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, translation
    return transform
