"""The reference odometry on the shipped KITTI frames, and its contracts.

Targets (issue 11), asserted for both detectors on the fixture frames of two sequences with
different cameras (00: frames 0–99, 84 m; 07: frames 0–59, 22 m and a 95° turn): gt-scale ATE
after Sim(3) <= 0.11 m on 00 and <= 0.03 m on 07 (half the exercise text's pipeline on the full
sequences); ground-plane scale, no ground truth: |scale_ratio - 1| <= 0.03 and ATE after SE(3)
<= 1 % of the path on each.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import pytest

from conftest import FIXTURES, SHARED_DATA
from visual_odom.calibration import estimate_intrinsics, load_calibration
from visual_odom.odometry import (
    DETECTOR_NAMES,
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
KITTI07 = FIXTURES / "kitti07_60f"
GT_ATE_TARGET_M = {"00": 0.11, "07": 0.03}


class Drive(NamedTuple):
    images: list[np.ndarray]
    camera: CameraIntrinsics
    truth: np.ndarray
    motions: list[MotionEstimate]


def _drive(folder: Path, params: OdometryParams) -> Drive:
    """The frames of a KITTI folder, its calibration and ground truth, and one odometry run."""
    images = [
        np.asarray(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE))
        for p in sorted((folder / "image_0").glob("*.png"))
    ]
    camera = load_calibration(folder / "calib.txt")
    odometry = MotionTracker(camera, params)
    return Drive(images, camera, read_kitti(folder / "poses.txt"), [odometry.process(i) for i in images])


@pytest.fixture(scope="module")
def drive(kitti_dir: Path) -> Drive:
    """KITTI 00 with the default odometry."""
    return _drive(kitti_dir, OdometryParams())


@pytest.fixture(scope="module", params=[(s, d) for s in GT_ATE_TARGET_M for d in DETECTOR_NAMES], ids=str)
def any_drive(request: pytest.FixtureRequest, kitti_dir: Path) -> tuple[str, Drive]:
    """Each sequence with each detector."""
    sequence, detector = request.param
    return sequence, _drive(kitti_dir if sequence == "00" else KITTI07, OdometryParams(detector=detector))


def integrate(motions: list[MotionEstimate], policy: GroundTruthScale | GroundPlaneScale) -> np.ndarray:
    integrator = PoseIntegrator()
    return np.array([integrator.update(m, policy.scale_m(m)) for m in motions])


def test_ground_truth_scale_meets_the_ate_target(any_drive: tuple[str, Drive]) -> None:
    sequence, drive = any_drive
    poses = integrate(drive.motions, GroundTruthScale(drive.truth[:, :3, 3]))
    assert all(m.motion_estimate_valid for m in drive.motions[1:])
    assert metrics.ate_sim3_rmse_m(poses, drive.truth) <= GT_ATE_TARGET_M[sequence]


def test_ground_plane_scale_meets_the_targets_without_ground_truth(any_drive: tuple[str, Drive]) -> None:
    _, drive = any_drive
    poses = integrate(
        drive.motions, GroundPlaneScale(GroundPlaneParams(camera_height_m=KITTI_CAMERA_HEIGHT_M))
    )
    assert abs(metrics.scale_ratio(poses, drive.truth) - 1.0) <= 0.03
    assert metrics.ate_se3_rmse_m(poses, drive.truth) <= 0.01 * metrics.path_length_m(drive.truth)


def test_the_relative_scale_is_the_ratio_of_true_motion_lengths(any_drive: tuple[str, Drive]) -> None:
    _, drive = any_drive
    lengths = [
        np.linalg.norm(drive.truth[m.frame, :3, 3] - drive.truth[m.keyframe, :3, 3])
        for m in drive.motions[1:]
    ]
    measured = np.array([m.relative_scale for m in drive.motions[2:]])
    assert np.isnan(drive.motions[1].relative_scale)  # the first motion has nothing to compare with
    assert np.all(np.isfinite(measured))
    errors = np.abs(np.log(measured * lengths[:-1] / np.array(lengths[1:])))
    assert np.median(errors) < 0.01 and np.percentile(errors, 90) < 0.05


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
    with pytest.raises(OdometryError, match="shi-tomasi, fast"):
        OdometryParams(detector="harris")  # type: ignore[arg-type]  # what an untyped caller can pass
    with pytest.raises(OdometryError, match="quality_level"):
        OdometryParams(quality_level=1.5)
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


def test_the_estimator_gives_each_motions_points_in_metres_in_camera_0s_frame(drive: Drive) -> None:
    """With true lengths, the road under the cameras lies 1.65 m below them (KITTI's height).

    Frames 20–40: over the first ten frames of 00 the triangulated road lies 10-20 % too deep
    (the ground-plane scale runs short there too)."""
    odometer = TrajectoryEstimator(MotionTracker(drive.camera), GroundTruthScale(drive.truth[:, :3, 3]))
    odometer.process(drive.images[0])
    assert len(odometer.points_m()) == 0  # no motion yet
    road = GroundPlaneScale(GroundPlaneParams(camera_height_m=KITTI_CAMERA_HEIGHT_M))
    heights: list[float] = []
    for frame, image in enumerate(drive.images[1:41], start=1):
        motion, pose = odometer.process(image)
        if frame < 20:
            continue
        points = odometer.points_m(max_range_m=30.0)
        assert 100 < len(points) <= len(motion.points)
        in_camera = (points - pose[:3, 3]) @ pose[:3, :3]  # camera 0's frame -> this camera's
        assert np.median(in_camera[:, 2]) > 0 and np.linalg.norm(in_camera, axis=1).max() < 40.0
        height = road.plane_distance(in_camera)
        if height is not None:
            heights.append(height)
    assert len(heights) > 15 and np.median(heights) == pytest.approx(KITTI_CAMERA_HEIGHT_M, abs=0.1)
    odometer.reset()
    assert len(odometer.points_m()) == 0


def _motion(
    frame: int, keyframe: int, points: np.ndarray, valid: bool = True, relative_scale: float = float("nan")
) -> MotionEstimate:
    direction = np.array([0.0, 0.0, 1.0])
    return MotionEstimate(
        frame, keyframe, np.eye(3), direction, points, relative_scale, 0, 0, 0.0, valid, valid, False
    )


def _road(distance: float, rng: np.random.Generator, count: int = 60) -> np.ndarray:
    """Points on a level road ``distance`` below the camera (y down), plus clutter above it."""
    road = np.column_stack([rng.uniform(-4, 4, count), np.full(count, distance), rng.uniform(3, 15, count)])
    clutter = np.column_stack(
        [rng.uniform(-4, 4, 20), rng.uniform(-2, 0.8 * distance, 20), rng.uniform(3, 15, 20)]
    )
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


def test_ground_plane_scale_follows_a_speeding_car_without_lag() -> None:
    """Speed up 5 % a frame: with the odometry's relative scale, each motion gets its own
    length at once (a median of recent speeds would trail two frames behind, 10 % short)."""
    rng = np.random.default_rng(3)
    policy = GroundPlaneScale(GroundPlaneParams(camera_height_m=1.5))
    speeds = 0.5 * 1.05 ** np.arange(12)
    for k, speed in enumerate(speeds, start=1):
        relative = float("nan") if k == 1 else 1.05
        scale = policy.scale_m(_motion(k, k - 1, _road(1.5 / speed, rng), relative_scale=relative))
        assert scale == pytest.approx(speed, rel=1e-6)
    # A motion without a plane keeps the unit: its length follows the relative scale alone.
    sky = np.column_stack([rng.uniform(-4, 4, 50), rng.uniform(-5, -1, 50), rng.uniform(5, 20, 50)])
    assert policy.scale_m(_motion(13, 12, sky, relative_scale=1.05)) == pytest.approx(speeds[-1] * 1.05)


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


def test_the_detector_is_a_flag_and_a_parameter_of_the_odometer_node() -> None:
    from visual_odom.errors import OdometerParameterError
    from visual_odom.odometer._parameters import PARAMETERS, parameter_overrides_from, settings_from

    defaults = {spec.name: spec.default for spec in PARAMETERS}
    assert defaults["detector"] == "shi-tomasi"
    [override] = parameter_overrides_from(["--detector", "fast"])
    assert (override.name, override.value) == ("detector", "fast")
    assert settings_from(defaults | {"detector": "fast"}).odometry.detector == "fast"
    with pytest.raises(OdometerParameterError, match="parameter detector must be one of shi-tomasi, fast"):
        settings_from(defaults | {"detector": "harris"})
    with pytest.raises(OdometerParameterError, match="invalid choice: 'harris'"):
        parameter_overrides_from(["--detector", "harris"])
