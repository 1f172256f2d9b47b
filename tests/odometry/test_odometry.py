"""The reference odometry on the 100 KITTI frames of the fixture, and its contracts.

Targets asserted on the fixture (frames 0–99, ~70 m) are the issue's targets for the 300-frame
sequence, unchanged: gt-scale ATE after Sim(3) <= 0.15 m; ground-plane scale (no ground truth)
|scale_ratio - 1| <= 0.03 and ATE after SE(3) <= 2 % of the path length.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import pytest

from conftest import SHARED_DATA
from visual_odom.calibration import estimate_intrinsics, load_calibration
from visual_odom.odometry import (
    GroundPlaneParams,
    GroundPlaneScale,
    GroundTruthScale,
    MotionEstimate,
    MotionTracker,
    OdometryError,
    OdometryParams,
    PoseIntegrator,
    TrajectoryEstimator,
    UnitScale,
)
from visual_odom.trajectory import metrics
from visual_odom.trajectory.files import read_kitti
from visual_odom.types import CameraIntrinsics

CREEK = SHARED_DATA / "creek.mp4"
"""Real footage without calibration."""
KITTI_CAMERA_HEIGHT_M = 1.65


class Drive(NamedTuple):
    images: list[np.ndarray]
    camera: CameraIntrinsics
    truth: np.ndarray
    motions: list[MotionEstimate]


@pytest.fixture(scope="module")
def drive(kitti_dir: Path) -> Drive:
    """The fixture frames, their calibration and ground truth, and one odometry run over them."""
    images = [np.asarray(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in sorted((kitti_dir / "image_0").glob("*.png"))]
    camera = load_calibration(kitti_dir / "calib.txt")
    odometry = MotionTracker(camera)
    return Drive(images, camera, read_kitti(kitti_dir / "poses.txt"), [odometry.process(i) for i in images])


def integrate(motions: list[MotionEstimate], policy: GroundTruthScale | GroundPlaneScale) -> np.ndarray:
    integrator = PoseIntegrator()
    return np.array([integrator.update(m, policy.scale_m(m)) for m in motions])


def test_ground_truth_scale_meets_the_ate_target(drive: Drive) -> None:
    poses = integrate(drive.motions, GroundTruthScale(drive.truth[:, :3, 3]))
    assert all(m.motion_estimate_valid for m in drive.motions[1:])
    assert metrics.ate_sim3_rmse_m(poses, drive.truth) <= 0.15


def test_ground_plane_scale_meets_the_targets_without_ground_truth(drive: Drive) -> None:
    poses = integrate(drive.motions, GroundPlaneScale(GroundPlaneParams(camera_height_m=KITTI_CAMERA_HEIGHT_M)))
    assert abs(metrics.scale_ratio(poses, drive.truth) - 1.0) <= 0.03
    assert metrics.ate_se3_rmse_m(poses, drive.truth) <= 0.02 * metrics.path_length_m(drive.truth)


def test_motions_are_in_the_camera_optical_frame(drive: Drive) -> None:
    """Forward driving is +z; each motion is the camera's pose in the keyframe's frame."""
    for motion in drive.motions[1:20]:
        true = np.linalg.inv(drive.truth[motion.keyframe]) @ drive.truth[motion.frame]
        true_direction = true[:3, 3] / np.linalg.norm(true[:3, 3])
        assert np.degrees(np.arccos(np.clip(motion.direction @ true_direction, -1, 1))) < 5.0
        angle = np.linalg.norm(cv2.Rodrigues(true[:3, :3].T @ motion.rotation)[0])
        assert np.degrees(angle) < 0.5
        assert motion.direction[2] > 0.99
    points = drive.motions[1].points
    assert len(points) > 100 and np.median(points[:, 2]) > 0  # in front of the keyframe camera


def test_the_odometry_api_has_no_ground_truth_input() -> None:
    assert list(inspect.signature(MotionTracker).parameters) == ["camera", "params"]
    assert list(inspect.signature(MotionTracker.process).parameters) == ["self", "image"]
    assert not [name for name in OdometryParams.__dataclass_fields__ if "truth" in name or "gt" in name]


def test_a_repeated_image_is_skipped_not_integrated(drive: Drive) -> None:
    odometry = MotionTracker(drive.camera)
    first = odometry.process(drive.images[0])
    again = odometry.process(drive.images[0])
    assert first.keyframe_changed and not first.got_lost
    assert not again.motion_estimate_valid and not again.keyframe_changed and not again.got_lost
    assert again.keyframe == 0 and again.num_matches >= odometry.params.min_tracks
    moved = odometry.process(drive.images[1])
    assert moved.motion_estimate_valid and moved.keyframe == 0 and moved.frame == 2
    pose = PoseIntegrator().update(again, 5.0)
    np.testing.assert_array_equal(pose, np.eye(4))  # a skipped frame stays at its keyframe


def test_a_black_image_gets_the_odometry_lost_and_it_restarts(drive: Drive) -> None:
    odometry = MotionTracker(drive.camera)
    odometry.process(drive.images[0])
    odometry.process(drive.images[1])
    black = np.zeros_like(drive.images[2])
    lost = odometry.process(black)
    assert lost.got_lost and not lost.motion_estimate_valid and lost.num_inliers == 0
    still_lost = odometry.process(black)
    assert still_lost.got_lost and not still_lost.keyframe_changed
    restarted = odometry.process(drive.images[3])
    assert restarted.keyframe_changed and not restarted.got_lost and not restarted.motion_estimate_valid
    assert odometry.process(drive.images[4]).motion_estimate_valid


def test_bgr_images_give_the_motion_of_their_gray_version(drive: Drive) -> None:
    from_gray, from_bgr = MotionTracker(drive.camera), MotionTracker(drive.camera)
    for frame in range(3):
        a = from_gray.process(drive.images[frame])
        b = from_bgr.process(cv2.cvtColor(drive.images[frame], cv2.COLOR_GRAY2BGR))
        np.testing.assert_array_equal(a.rotation, b.rotation)
        np.testing.assert_array_equal(a.direction, b.direction)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((40, 60), np.float32), "uint8"),
        (np.zeros((40, 60, 4), np.uint8), "BGR"),
        (np.zeros(60, np.uint8), "BGR"),
        ([[0, 1], [2, 3]], "uint8"),
    ],
)
def test_bad_images_are_refused_with_what_to_do(image: np.ndarray, message: str) -> None:
    with pytest.raises(OdometryError, match=message):
        MotionTracker(np.eye(3)).process(image)


def test_bad_cameras_parameters_and_size_changes_are_refused(drive: Drive) -> None:
    with pytest.raises(OdometryError, match="3×3"):
        MotionTracker(np.eye(4))
    with pytest.raises(OdometryError, match="fx, fy > 0"):
        MotionTracker(np.diag([-1.0, 1.0, 1.0]))
    with pytest.raises(OdometryError, match="max_features"):
        OdometryParams(max_features=0)
    with pytest.raises(OdometryError, match="odd"):
        OdometryParams(lk_window=10)
    with pytest.raises(OdometryError, match="camera_height_m"):
        GroundPlaneParams(camera_height_m=0.0)
    odometry = MotionTracker(drive.camera)
    odometry.process(drive.images[0])
    with pytest.raises(OdometryError, match="reset"):
        odometry.process(drive.images[1][:, :600])
    odometry.reset()
    assert odometry.process(drive.images[1][:, :600]).frame == 0


def test_the_odometer_chains_odometry_scale_and_poses(drive: Drive) -> None:
    odometer = TrajectoryEstimator(MotionTracker(drive.camera), GroundTruthScale(drive.truth[:, :3, 3]))
    poses = [odometer.process(image)[1] for image in drive.images[:10]]
    expected = integrate(drive.motions[:10], GroundTruthScale(drive.truth[:, :3, 3]))
    np.testing.assert_allclose(poses, expected)
    odometer.reset()
    motion, pose = odometer.process(drive.images[5])
    assert motion.frame == 0 and np.array_equal(pose, np.eye(4))


def _motion(frame: int, keyframe: int, points: np.ndarray, valid: bool = True) -> MotionEstimate:
    return MotionEstimate(frame, keyframe, np.eye(3), np.array([0.0, 0.0, 1.0]), points, 0, 0, 0.0, valid, valid, False)


def _road(distance: float, rng: np.random.Generator, count: int = 60) -> np.ndarray:
    """Points on a level road ``distance`` below the camera (y down), plus clutter above it."""
    road = np.column_stack([rng.uniform(-4, 4, count), np.full(count, distance), rng.uniform(3, 15, count)])
    clutter = np.column_stack([rng.uniform(-4, 4, 20), rng.uniform(-2, 0.8 * distance, 20), rng.uniform(3, 15, 20)])
    return np.vstack([road, clutter])


def test_ground_plane_scale_is_height_over_plane_distance_filtered_over_time() -> None:
    rng = np.random.default_rng(1)
    policy = GroundPlaneScale(GroundPlaneParams(camera_height_m=1.5))
    # Baselines of 0.5 m: the unit-baseline road is 1.5 / 0.5 = 3 baselines below the camera.
    scales = [policy.scale_m(_motion(k, k - 1, _road(3.0, rng))) for k in range(1, 6)]
    np.testing.assert_allclose(scales, 0.5, rtol=1e-9)
    assert policy.scale_m(_motion(6, 4, _road(1.5, rng))) == pytest.approx(1.0)  # two frames: 2 × 0.5
    # One wild plane (scale 5 m) is an outlier; a frame without road keeps the filtered speed.
    assert policy.scale_m(_motion(7, 6, _road(0.3, rng))) == pytest.approx(0.5)
    sky = np.column_stack([rng.uniform(-4, 4, 50), rng.uniform(-5, -1, 50), rng.uniform(5, 20, 50)])
    assert policy.scale_m(_motion(8, 7, sky)) == pytest.approx(0.5)
    assert policy.scale_m(_motion(9, 8, sky, valid=False)) == 0.0
    policy.reset()
    assert policy.scale_m(_motion(1, 0, sky)) == 0.0  # no plane seen yet: no scale


def test_ground_plane_scale_rejects_planes_far_from_the_expected_normal() -> None:
    rng = np.random.default_rng(2)
    road = _road(3.0, rng)[:60]
    tilted = road @ cv2.Rodrigues(np.array([np.radians(10.0), 0.0, 0.0]))[0].T
    policy = GroundPlaneScale(GroundPlaneParams(camera_height_m=1.5))
    assert policy.plane_distance(tilted) is None
    pitched = GroundPlaneScale(GroundPlaneParams(camera_height_m=1.5, camera_pitch_rad=np.radians(10.0)))
    assert pitched.plane_distance(tilted) == pytest.approx(3.0)


def test_ground_truth_and_unit_scales() -> None:
    truth = {0: (0.0, 0.0, 0.0), 3: (0.0, 0.0, 2.0), 4: (1.0, 0.0, 2.0)}
    assert GroundTruthScale(truth).scale_m(_motion(3, 0, np.empty((0, 3)))) == pytest.approx(2.0)
    assert GroundTruthScale(truth).scale_m(_motion(4, 3, np.empty((0, 3)), valid=False)) == 0.0
    assert UnitScale().scale_m(_motion(4, 3, np.empty((0, 3)))) == 1.0


def test_the_integrator_chains_keyframe_motions() -> None:
    integrator = PoseIntegrator()
    turn = cv2.Rodrigues(np.array([0.0, np.radians(90.0), 0.0]))[0]  # yaw to the right
    first = _motion(1, 0, np.empty((0, 3)))._replace(rotation=turn)
    pose = integrator.update(first, 2.0)
    np.testing.assert_allclose(pose[:3, 3], [0.0, 0.0, 2.0])
    pose = integrator.update(_motion(2, 1, np.empty((0, 3))), 1.0)  # forward, now along camera 0's +x
    np.testing.assert_allclose(pose[:3, 3], [1.0, 0.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], turn)


@pytest.mark.skipif(not CREEK.exists(), reason="needs the shared creek footage")
def test_uncalibrated_video_tracks_and_reports_when_lost() -> None:
    capture = cv2.VideoCapture(str(CREEK))
    frames = []
    while (frame := capture.read()[1]) is not None:
        frames.append(frame)
    height, width = frames[0].shape[:2]
    odometry = MotionTracker(estimate_intrinsics(width, height))
    motions = [odometry.process(frame) for frame in frames]
    params = odometry.params
    assert sum(m.motion_estimate_valid for m in motions) > len(frames) // 2
    for m in motions:
        if m.got_lost:
            assert not m.motion_estimate_valid
            assert m.num_matches < params.min_tracks or m.num_inliers < params.min_inliers
        if m.motion_estimate_valid:
            assert m.num_inliers >= params.min_inliers and not m.got_lost
