"""Chaining relative motions into poses in the optical frame of camera 0 at frame 0."""

from __future__ import annotations

import numpy as np

from ._odometer import MotionTracker
from ._scale import ScalePolicy
from ._types import MotionEstimate


class PoseIntegrator:
    """The pose of the camera at each frame, chained from keyframe to keyframe.

    A pose is a 4×4 ``[R|t]`` mapping points from the camera at that frame into camera 0 at
    frame 0 (the KITTI ``poses.txt`` convention; x right, y down, z forward); frame 0 is identity.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._keyframe_pose = np.eye(4)

    @property
    def keyframe_pose(self) -> np.ndarray:
        """4×4 pose of the keyframe the next motion starts from (camera → camera 0)."""
        return self._keyframe_pose.copy()

    def update(self, motion: MotionEstimate, scale_m: float) -> np.ndarray:
        """The pose at ``motion.frame``; ``scale_m``: length of ``motion.direction`` in metres.

        Without a valid motion the camera is taken to stay where the keyframe was.
        """
        pose = self._keyframe_pose.copy()
        if motion.motion_estimate_valid:
            relative = np.eye(4)
            relative[:3, :3] = motion.rotation
            relative[:3, 3] = scale_m * motion.direction
            pose = pose @ relative
        if motion.keyframe_changed:
            self._keyframe_pose = pose
        return pose


class TrajectoryEstimator:
    """Odometry, scale policy and integration in one call: image in, metric pose out."""

    def __init__(self, odometry: MotionTracker, scale: ScalePolicy) -> None:
        self.odometry = odometry
        self.scale = scale
        self._integrator = PoseIntegrator()
        self._points = np.empty((0, 3))
        self._ranges = np.empty(0)

    def reset(self) -> None:
        """Start over: the next image is frame 0, at the origin."""
        self.odometry.reset()
        self.scale.reset()
        self._integrator.reset()
        self._points, self._ranges = np.empty((0, 3)), np.empty(0)

    def process(self, image: np.ndarray) -> tuple[MotionEstimate, np.ndarray]:
        """The motion estimate of ``image`` and the 4×4 pose of its camera in camera 0's frame."""
        motion = self.odometry.process(image)
        keyframe_pose = self._integrator.keyframe_pose
        scale_m = self.scale.scale_m(motion)
        pose = self._integrator.update(motion, scale_m)
        # The motion's inliers, metric, in the keyframe's camera and then in camera 0's frame.
        self._points, self._ranges = np.empty((0, 3)), np.empty(0)
        if motion.motion_estimate_valid and scale_m > 0:
            local = scale_m * motion.points
            self._points = local @ keyframe_pose[:3, :3].T + keyframe_pose[:3, 3]
            self._ranges = np.linalg.norm(local, axis=1)
        return motion, pose

    def points_m(self, max_range_m: float = 40.0) -> np.ndarray:
        """N×3 points the last motion triangulated (camera 0's frame, metres, like the poses),
        those within ``max_range_m`` of the camera that saw them first (farther ones are mostly
        depth noise); empty when the last frame gave no motion or no scale."""
        points: np.ndarray = self._points[self._ranges <= max_range_m]
        return points
