"""Reference monocular visual odometry: images and intrinsics in, relative motions out.

Frames: every pose and position is in a camera optical frame (x right, y down, z forward,
metres); integrated poses are those of the camera at each frame in camera 0 at frame 0 (the
KITTI ``poses.txt`` convention). Scale comes from a separate, swappable policy::

    odometer = TrajectoryEstimator(MotionTracker(intrinsics), GroundPlaneScale(GroundPlaneParams(1.65)))
    motion, pose = odometer.process(image)   # pose: 4×4, camera → camera 0
"""

from ..errors import OdometryError
from ._integrate import PoseIntegrator, TrajectoryEstimator
from ._odometer import MotionTracker
from ._scale import (
    SCALE_NAMES,
    GroundPlaneParams,
    GroundPlaneScale,
    GroundTruthScale,
    ScaleName,
    ScalePolicy,
    UnitScale,
    scale_policy,
)
from ._types import DETECTOR_NAMES, DetectorName, MotionEstimate, OdometryParams

__all__ = [
    "DETECTOR_NAMES",
    "SCALE_NAMES",
    "DetectorName",
    "GroundPlaneParams",
    "GroundPlaneScale",
    "GroundTruthScale",
    "MotionEstimate",
    "MotionTracker",
    "OdometryError",
    "OdometryParams",
    "PoseIntegrator",
    "ScaleName",
    "ScalePolicy",
    "TrajectoryEstimator",
    "UnitScale",
    "scale_policy",
]
