"""Value types of the odometry: its parameters, its per-frame estimate, its error."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal, NamedTuple, get_args

import numpy as np

from ..errors import OdometryError

DetectorName = Literal["shi-tomasi", "fast"]
"""Corner detectors by the names the commands and solutions take (``--detector NAME``)."""
DETECTOR_NAMES: tuple[DetectorName, ...] = get_args(DetectorName)


@dataclass(frozen=True)
class OdometryParams:
    """Tuning of the reference odometry; pixel values refer to the input image.

    Nothing here depends on a data set: thresholds are in pixels of the image the VO is given.
    """

    detector: DetectorName = "shi-tomasi"
    """``shi-tomasi``: goodFeaturesToTrack (minimum eigenvalue) run per bucket cell, each cell
    against its own strongest corner; ``fast``: FAST corners, the strongest of each cell."""
    max_features: int = 500
    """Number of tracks to keep alive; bucketing spreads them over the image."""
    bucket_width: int = 64
    bucket_height: int = 64
    """Grid cell of the bucketing; each cell holds at most ``max_features / cells`` features."""
    fast_threshold: int = 20
    """FAST intensity threshold of a corner; cells keep their strongest corners only."""
    quality_level: float = 0.01
    """Shi-Tomasi: a corner's minimum eigenvalue is at least this share of its cell's best."""
    min_eigenvalue: float = 1e-4
    """Shi-Tomasi: and at least this (cornerMinEigenVal's unit, 3×3 block on the half-resolution
    image): a flat cell (sky, smooth asphalt) gets no corners rather than ones LK cannot follow."""
    min_distance: int = 8
    """New corners keep this far (pixels) from each other and from the tracks alive."""
    redetect_ratio: float = 0.6
    """Re-detect at a keyframe once fewer than this share of the tracks of the last detection
    survive (relative, as a weakly textured image never fills every bucket). At 0.8 KITTI
    re-detected at every frame; 0.6 every other one, with the same accuracy on 00 and 07 and
    ~0.6 ms (Shi-Tomasi) to 1.3 ms (FAST) less per frame."""
    lk_window: int = 11
    lk_levels: int = 3
    """Lucas-Kanade window side (pixels) and pyramid levels above the full image."""
    fb_threshold: float = 0.5
    """Forward-backward check: a track survives when tracking it back lands this close (px)."""
    ransac_iters: int = 1000
    ransac_prob: float = 0.999
    inlier_threshold: float = 0.3
    """Essential-matrix RANSAC: iterations, confidence and inlier distance (pixels, ~3σ of
    forward-backward-checked LK tracks)."""
    motion_threshold: float = 2.0
    """Keyframe policy: integrate a frame only when the median track moved this far (pixels)."""
    max_depth: float = 100.0
    """Relative scale: tracks triangulated farther than this many baselines (parallax under
    ~0.6°) do not count. At 50 the slow start of KITTI 07 (0.17 m a frame) had too few."""
    map_refinement: bool = True
    """Refine each two-view motion on the tracks triangulated from the keyframe where each was
    first seen (a motion-only bundle adjustment, ``_refine.py``). ATE Sim(3), gt scale,
    Shi-Tomasi / FAST: KITTI 00 0.156 / 0.149 m without, 0.107 / 0.097 m with it; 07
    0.050 / 0.040 m and 0.046 / 0.048 m; ~0.6 ms a frame."""
    min_tracks: int = 30
    min_inliers: int = 20
    """Fewer tracks, or fewer essential-matrix inliers, than this: the VO got lost."""

    def __post_init__(self) -> None:
        if self.detector not in DETECTOR_NAMES:
            raise OdometryError(
                f"OdometryParams.detector must be one of {', '.join(DETECTOR_NAMES)}, not {self.detector!r}"
            )
        for field in fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, str | bool) and value <= 0:
                raise OdometryError(f"OdometryParams.{field.name} must be positive, not {value}")
        if self.redetect_ratio > 1.0 or self.ransac_prob >= 1.0 or self.quality_level >= 1.0:
            raise OdometryError(
                "OdometryParams.redetect_ratio must be <= 1, ransac_prob and quality_level < 1"
            )
        if self.lk_window % 2 == 0:
            raise OdometryError(f"OdometryParams.lk_window must be odd, not {self.lk_window}")


class MotionEstimate(NamedTuple):
    """What one frame told the odometry: the relative motion since the keyframe, and why.

    Frames are counted from 0 by the odometry (``reset`` restarts the count). Motion is up to
    scale: ``direction`` has unit length, a scale policy gives its length in metres.
    """

    frame: int
    """Index of this frame."""
    keyframe: int
    """Index of the keyframe the motion is relative to."""
    rotation: np.ndarray
    """3×3 orientation of this camera in the keyframe's optical frame (maps points from this
    camera into the keyframe camera); identity when the estimate is not valid."""
    direction: np.ndarray
    """Unit position of this camera in the keyframe's optical frame; zeros when not valid."""
    points: np.ndarray
    """N×3 inlier points triangulated in the keyframe's optical frame, in units of the
    keyframe-to-frame baseline (for the ground-plane scale); empty when not valid."""
    relative_scale: float
    """Length of this motion in units of the previous valid one (from the depths of the tracks
    both triangulated); NaN when unknown (first motion, after a restart, too few tracks)."""
    num_matches: int
    """Tracks that survived Lucas-Kanade and the forward-backward check."""
    num_inliers: int
    """Tracks consistent with the essential matrix (0 when none was estimated)."""
    runtime_ms: float
    keyframe_changed: bool
    """This frame is the keyframe of the next frames (always so when the estimate is valid)."""
    motion_estimate_valid: bool
    """``rotation``/``direction`` hold a motion; when False the camera is taken not to move."""
    got_lost: bool
    """Tracking failed: the motion since the keyframe is unknown, the VO restarts from here."""
