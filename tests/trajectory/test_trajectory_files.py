"""TUM and KITTI trajectory files: round trips in tmp_path, and agreement with evo's readers."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from evo.core.trajectory import PosePath3D, PoseTrajectory3D
from evo.tools import file_interface

from visual_odom.geometry import quat_xyzw_from_rotation, rotation_from_quat_xyzw
from visual_odom.trajectory.files import (
    TrajectoryFileError,
    pose_of,
    read_kitti,
    read_tum,
    stamped_pose,
    write_kitti,
    write_tum,
)
from visual_odom.types import StampedPose


@pytest.fixture
def truth(kitti_dir: Path) -> np.ndarray:
    poses: np.ndarray = read_kitti(kitti_dir / "poses.txt")
    return poses


def _stamped(poses: np.ndarray) -> list[StampedPose]:
    """Stamps 0.1037359 s apart, as KITTI's, with nanosecond digits a float would round away."""
    return [stamped_pose(1_700_000_000_123_456_789 + k * 103_735_900, pose) for k, pose in enumerate(poses)]


def test_kitti_poses_read_as_the_file_says(kitti_dir: Path, truth: np.ndarray) -> None:
    rows = np.loadtxt(kitti_dir / "poses.txt")
    assert truth.shape == (len(rows), 4, 4)
    np.testing.assert_array_equal(truth[:, :3, :].reshape(len(rows), 12), rows)
    np.testing.assert_array_equal(truth[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (len(rows), 1)))


def test_kitti_round_trip_and_evo_reads_it(tmp_path: Path, truth: np.ndarray) -> None:
    write_kitti(tmp_path / "est.txt", truth)
    np.testing.assert_allclose(read_kitti(tmp_path / "est.txt"), truth, rtol=1e-9, atol=1e-12)
    evo_poses = np.array(file_interface.read_kitti_poses_file(str(tmp_path / "est.txt")).poses_se3)
    np.testing.assert_allclose(evo_poses, truth, rtol=1e-9, atol=1e-12)
    file_interface.write_kitti_poses_file(str(tmp_path / "evo.txt"), PosePath3D(poses_se3=list(truth)))
    np.testing.assert_allclose(read_kitti(tmp_path / "evo.txt"), truth, atol=1e-12)


def test_tum_round_trip_keeps_nanoseconds(tmp_path: Path, truth: np.ndarray) -> None:
    positions = _stamped(truth)
    write_tum(tmp_path / "est.tum", positions)
    assert read_tum(tmp_path / "est.tum") == positions
    first = (tmp_path / "est.tum").read_text().splitlines()[0].split()
    assert first[0] == "1700000000.123456789" and len(first) == 8


def test_tum_agrees_with_evo_both_ways(tmp_path: Path, truth: np.ndarray) -> None:
    positions = _stamped(truth)
    write_tum(tmp_path / "ours.tum", positions)
    theirs = file_interface.read_tum_trajectory_file(str(tmp_path / "ours.tum"))
    np.testing.assert_allclose(theirs.positions_xyz, truth[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(
        np.array(theirs.poses_se3)[:, :3, :3], [pose_of(p)[:3, :3] for p in positions], atol=1e-12
    )
    np.testing.assert_allclose(theirs.timestamps, [p.stamp_ns * 1e-9 for p in positions], rtol=1e-15)

    stamps = np.arange(len(truth)) * 0.1
    quat_wxyz = np.roll([quat_xyzw_from_rotation(pose[:3, :3]) for pose in truth], 1, axis=1)
    file_interface.write_tum_trajectory_file(
        str(tmp_path / "evo.tum"), PoseTrajectory3D(truth[:, :3, 3], quat_wxyz, stamps)
    )
    read = read_tum(tmp_path / "evo.tum")
    assert [p.stamp_ns for p in read] == [round(s * 1e9) for s in stamps]
    np.testing.assert_allclose([p.xyz for p in read], truth[:, :3, 3], atol=1e-12)


def test_tum_skips_comments_and_blank_lines(tmp_path: Path) -> None:
    (tmp_path / "t.tum").write_text("# stamp x y z qx qy qz qw\n\n1.5 1 2 3 0 0 0 1\n  # end\n")
    assert read_tum(tmp_path / "t.tum") == [StampedPose(1_500_000_000, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))]


def test_quaternions_and_rotations_agree() -> None:
    rng = np.random.default_rng(3)
    for rvec in [*rng.normal(0, 1.5, (20, 3)), np.array([np.pi, 0.0, 0.0]), np.zeros(3)]:
        rotation = cv2.Rodrigues(rvec)[0]
        quat = quat_xyzw_from_rotation(rotation)
        assert quat[3] >= 0 and np.linalg.norm(quat) == pytest.approx(1.0)
        np.testing.assert_allclose(rotation_from_quat_xyzw(quat), rotation, atol=1e-12)
    np.testing.assert_allclose(rotation_from_quat_xyzw((0.0, 0.0, 0.0, 2.0)), np.eye(3))


@pytest.mark.parametrize(
    ("reader", "text", "message"),
    [
        (read_tum, "1.0 2 3\n", r"t\.txt:1: expected 'stamp x y z qx qy qz qw' \(3 fields\)"),
        (read_tum, "0 0 0 0 0 0 0 1\nnow 1 2 3 0 0 0 1\n", r"t\.txt:2:"),
        (read_tum, "1 0 0 0 0 0 0 0\n", "zero quaternion"),
        (read_tum, "nan 0 0 0 0 0 0 1\n", r"t\.txt:1:"),
        (read_kitti, "1 0 0 0 0 1 0 0 0 0 1\n", r"t\.txt:1: expected 12 numbers .*\(11 numbers\)"),
        (read_kitti, "1 0 0 0 0 1 0 0 0 0 1 inf\n", "not finite"),
    ],
)
def test_malformed_files_name_the_line(tmp_path: Path, reader: object, text: str, message: str) -> None:
    (tmp_path / "t.txt").write_text(text)
    with pytest.raises(TrajectoryFileError, match=message):
        reader(tmp_path / "t.txt")  # type: ignore[operator]


def test_unreadable_and_unwritable_paths(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryFileError, match="cannot read"):
        read_tum(tmp_path / "missing.tum")
    with pytest.raises(TrajectoryFileError, match="cannot write"):
        write_kitti(tmp_path / "no" / "such" / "dir.txt", np.tile(np.eye(4), (2, 1, 1)))
    with pytest.raises(TrajectoryFileError, match="N×4×4"):
        write_kitti(tmp_path / "x.txt", np.zeros((3, 3)))
