"""The trajectory metrics against evo on the same trajectories, to 1e-6."""

from __future__ import annotations

import itertools
from pathlib import Path

import cv2
import numpy as np
import pytest
from evo.core import geometry, lie_algebra
from evo.core import metrics as evo_metrics
from evo.core.trajectory import PosePath3D

from visual_odom.trajectory import metrics
from visual_odom.trajectory.files import read_kitti

LENGTHS = metrics.KITTI_SHORT_SEGMENTS_M


def _drive(frames: int, rng: np.random.Generator) -> np.ndarray:
    """A car-like N×4×4 trajectory (camera frame: y down, z forward) with two turns."""
    poses = [np.eye(4)]
    for k in range(1, frames):
        yaw = np.radians(1.5) * np.sin(k / 40.0) + rng.normal(0, 0.002)
        step = np.eye(4)
        step[:3, :3] = cv2.Rodrigues(np.array([rng.normal(0, 0.001), yaw, rng.normal(0, 0.001)]))[0]
        step[:3, 3] = [rng.normal(0, 0.01), rng.normal(0, 0.005), 0.8 + 0.2 * np.sin(k / 25.0)]
        poses.append(poses[-1] @ step)
    return np.array(poses)


def _drifting_estimate(truth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``truth`` with accumulated relative-motion errors, a 7 % scale error and another origin."""
    poses = [np.eye(4)]
    for previous, current in itertools.pairwise(truth):
        step = np.linalg.inv(previous) @ current
        noise = np.eye(4)
        noise[:3, :3] = cv2.Rodrigues(rng.normal(0, 0.002, 3))[0]
        noise[:3, 3] = rng.normal(0, 0.02, 3)
        step = step @ noise
        step[:3, 3] *= 1.07
        poses.append(poses[-1] @ step)
    offset = np.eye(4)
    offset[:3, :3] = cv2.Rodrigues(np.array([0.1, -0.3, 0.2]))[0]
    offset[:3, 3] = [4.0, -1.0, 2.0]
    return offset @ np.array(poses)


@pytest.fixture(scope="module", params=["synthetic", "kitti"])
def pair(request: pytest.FixtureRequest, kitti_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(estimate, truth): a 320 m synthetic drive, or the fixture's 70 m of KITTI ground truth."""
    rng = np.random.default_rng(7)
    truth = _drive(400, rng) if request.param == "synthetic" else read_kitti(kitti_dir / "poses.txt")
    return _drifting_estimate(truth, rng), truth


def _path(poses: np.ndarray) -> PosePath3D:
    return PosePath3D(poses_se3=list(poses))


def _positions_only(poses: np.ndarray) -> PosePath3D:
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (len(poses), 1))
    return PosePath3D(positions_xyz=poses[:, :3, 3], orientations_quat_wxyz=identity)


def _evo_ape_rmse(estimate: np.ndarray, truth: np.ndarray, with_scale: bool) -> float:
    est, ref = _path(estimate), _path(truth)
    est.align(ref, correct_scale=with_scale)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(evo_metrics.StatisticsType.rmse))


def _devkit_pairs(truth: np.ndarray) -> list[tuple[int, int, float]]:
    """The KITTI devkit's segments: from every 10th frame to the first beyond each length."""
    distances = geometry.accumulated_distances(truth[:, :3, 3])
    pairs = []
    for first in range(0, len(truth), 10):
        for length in LENGTHS:
            beyond = np.flatnonzero(distances > distances[first] + length)
            if beyond.size:
                pairs.append((first, int(beyond[0]), length))
    return pairs


def _evo_segment_errors(
    est: PosePath3D, ref: PosePath3D, truth: np.ndarray
) -> tuple[list[float], list[float]]:
    """evo's relative pose error of every devkit segment, divided by its length."""
    translation, rotation = [], []
    for i, j, length in _devkit_pairs(truth):
        error = evo_metrics.RPE.rpe_base(
            ref.poses_se3[i], ref.poses_se3[j], est.poses_se3[i], est.poses_se3[j]
        )
        translation.append(float(np.linalg.norm(error[:3, 3])) / length)
        rotation.append(lie_algebra.so3_log_angle(error[:3, :3], degrees=True) / length)
    return translation, rotation


@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_alignment_matches_evo(pair: tuple[np.ndarray, np.ndarray], with_scale: bool) -> None:
    estimate, truth = pair
    ours = metrics.umeyama_alignment(estimate, truth, with_scale)
    rotation, translation, scale = geometry.umeyama_alignment(
        estimate[:, :3, 3].T, truth[:, :3, 3].T, with_scale
    )
    np.testing.assert_allclose(ours.rotation, rotation, atol=1e-6)
    np.testing.assert_allclose(ours.translation, translation, atol=1e-6)
    assert ours.scale == pytest.approx(scale, abs=1e-6)
    if with_scale:
        assert ours.scale == pytest.approx(1 / 1.07, rel=0.05)


def test_ate_matches_evo_with_and_without_scale(pair: tuple[np.ndarray, np.ndarray]) -> None:
    estimate, truth = pair
    assert metrics.ate_sim3_rmse_m(estimate, truth) == pytest.approx(
        _evo_ape_rmse(estimate, truth, True), abs=1e-6
    )
    assert metrics.ate_se3_rmse_m(estimate, truth) == pytest.approx(
        _evo_ape_rmse(estimate, truth, False), abs=1e-6
    )
    # Positions alone give the same ATE: it never uses orientation.
    assert metrics.ate_sim3_rmse_m(estimate[:, :3, 3], truth) == metrics.ate_sim3_rmse_m(estimate, truth)


def test_path_length_and_scale_ratio_match_evo(pair: tuple[np.ndarray, np.ndarray]) -> None:
    estimate, truth = pair
    assert metrics.path_length_m(truth) == pytest.approx(_path(truth).path_length, abs=1e-6)
    ratio = _path(estimate).path_length / _path(truth).path_length
    assert metrics.scale_ratio(estimate, truth) == pytest.approx(ratio, abs=1e-6)


def test_rpe_matches_evo_on_the_devkit_segments(pair: tuple[np.ndarray, np.ndarray]) -> None:
    estimate, truth = pair
    translation, rotation = _evo_segment_errors(_path(estimate), _path(truth), truth)
    assert len(translation) == len(metrics.segment_errors(estimate, truth))
    assert metrics.rpe_trans_pct(estimate, truth) == pytest.approx(100 * np.mean(translation), abs=1e-6)
    assert metrics.rpe_rot_deg_per_100m(estimate, truth) == pytest.approx(100 * np.mean(rotation), abs=1e-6)


def test_rpe_of_positions_only_compares_displacements(pair: tuple[np.ndarray, np.ndarray]) -> None:
    """Without orientations the estimate's heading at a segment start is unknown: evo with
    identity orientations on both sides computes the same translation error; rotation is NaN."""
    estimate, truth = pair
    translation, _ = _evo_segment_errors(_positions_only(estimate), _positions_only(truth), truth)
    assert metrics.rpe_trans_pct(estimate[:, :3, 3], truth) == pytest.approx(
        100 * np.mean(translation), abs=1e-6
    )
    assert np.isnan(metrics.rpe_rot_deg_per_100m(estimate[:, :3, 3], truth))


def test_lengths_without_a_segment_are_skipped(kitti_dir: Path) -> None:
    truth = read_kitti(kitti_dir / "poses.txt")  # ~70 m: no 100 m or 200 m segment
    lengths = {segment.length_m for segment in metrics.segment_errors(truth, truth)}
    assert lengths == {25.0, 50.0}
    assert metrics.rpe_trans_pct(truth, truth) == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(metrics.rpe_trans_pct(truth, truth, lengths_m=(500.0,)))


def test_a_perfect_estimate_has_no_error_and_ratio_one(kitti_dir: Path) -> None:
    truth = read_kitti(kitti_dir / "poses.txt")
    moved = metrics.Alignment(cv2.Rodrigues(np.array([0.0, 1.0, 0.0]))[0], np.array([1.0, 2.0, 3.0]), 2.0)
    estimate = moved.apply(truth[:, :3, 3])
    assert metrics.ate_sim3_rmse_m(estimate, truth) == pytest.approx(0.0, abs=1e-9)
    assert metrics.ate_se3_rmse_m(estimate, truth) > 1.0
    assert metrics.scale_ratio(estimate, truth) == pytest.approx(2.0)
    assert metrics.ate_sim3_rmse_m(truth[:, :3, 3], truth) == pytest.approx(0.0, abs=1e-9)


def test_bad_trajectories_are_refused() -> None:
    with pytest.raises(ValueError, match="associate"):
        metrics.ate_sim3_rmse_m(np.zeros((5, 3)), np.zeros((6, 3)))
    with pytest.raises(ValueError, match="N×3"):
        metrics.path_length_m(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="collinear"):
        metrics.ate_se3_rmse_m(np.zeros((5, 3)), np.arange(15.0).reshape(5, 3))
