"""``visual-odom eval``: the reference in lockstep on the shipped KITTI frames, scored."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import KITTI_FIXTURE, run_cli
from visual_odom.bundled import REFERENCE
from visual_odom.evaluation.scoring import METRIC_KEYS, score
from visual_odom.types import StampedPose


@pytest.fixture(scope="module")
def fixture_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """All 100 shipped frames (about 70 m of KITTI 00) as a bag."""
    from visual_odom.bagtools import kitti_to_bag

    return kitti_to_bag(KITTI_FIXTURE, tmp_path_factory.mktemp("eval") / "kitti00_100f")


def _eval(bag: Path, tmp_path: Path, *args: str) -> dict[str, float | int | None]:
    result = run_cli("eval", bag, *args, "--json", tmp_path / "metrics.json", timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    values = json.loads((tmp_path / "metrics.json").read_text())
    assert tuple(values) == METRIC_KEYS  # exactly these keys
    for key in values:
        assert key in result.stdout  # and the printed table
    return values


def test_gt_scale_meets_the_ate_target_and_writes_the_report(fixture_bag: Path, tmp_path: Path) -> None:
    values = _eval(fixture_bag, tmp_path, "--scale", "gt", "--out", str(tmp_path / "report"))
    assert values["frames_total"] == 100 and values["frames_estimated"] == 100
    assert values["ate_sim3_rmse_m"] <= 0.15  # type: ignore[operator]
    assert 80 < values["path_length_m"] < 90  # type: ignore[operator]
    assert values["rpe_rot_deg_per_100m"] is not None  # the reference publishes its orientation
    assert 0 < values["vo_ms_per_frame_median"] < 200  # type: ignore[operator]
    report = tmp_path / "report"
    for name in ("estimated.tum", "groundtruth.tum", "estimated.kitti", "groundtruth.kitti"):
        assert len((report / name).read_text().splitlines()) == 100, name
    image = cv2.imread(str(report / "report.png"))
    assert image is not None and image.shape[2] == 3 and image.std() > 0


def test_ground_scale_is_metric_without_ground_truth(fixture_bag: Path, tmp_path: Path) -> None:
    values = _eval(fixture_bag, tmp_path, "--scale", "ground")
    assert abs(values["scale_ratio"] - 1) <= 0.03  # type: ignore[operator]
    assert values["ate_se3_rmse_m"] <= 0.02 * values["path_length_m"]  # type: ignore[operator]


def test_frames_limits_the_run(fixture_bag: Path, tmp_path: Path) -> None:
    values = _eval(fixture_bag, tmp_path, "--scale", "unit", "--frames", "30")
    assert values["frames_total"] == 30 and values["frames_estimated"] == 30
    assert values["ate_sim3_rmse_m"] is not None


@pytest.mark.slow
def test_eval_needs_ground_truth(tmp_path: Path) -> None:
    from bagfactory import write_bag

    result = run_cli("eval", write_bag(tmp_path / "no_images"))
    assert result.returncode == 1
    assert (
        result.stderr.strip().startswith("visual-odom: error: ")
        and len(result.stderr.strip().splitlines()) == 1
    )


def test_score_leaves_rotation_out_for_point_estimates() -> None:
    truth = [StampedPose(k, (10 * np.sin(k / 60), 0.0, 10 * np.cos(k / 60))) for k in range(300)]
    estimate = [p._replace(xyz=tuple(2.0 * np.array(p.xyz))) for p in truth]  # right shape, twice the size
    values = score(
        estimate, truth, with_orientation=False, frames_total=310, time_per_frame_ms=[1.0, 3.0], wall_s=1.0
    )
    assert values["rpe_rot_deg_per_100m"] is None
    assert values["scale_ratio"] == pytest.approx(2.0, rel=1e-3)
    assert values["ate_sim3_rmse_m"] < 0.01 < values["ate_se3_rmse_m"]  # type: ignore[operator]
    assert (
        values["frames_total"] == 310
        and values["frames_estimated"] == 300
        and values["vo_ms_per_frame_median"] == 2.0
    )


@pytest.mark.slow
def test_reference_runs_on_video_without_ground_truth(video_file: Path, tmp_path: Path) -> None:
    reference = REFERENCE
    result = run_cli(
        "run", reference, "--video", video_file, "--lockstep", "--no-gui", "--out", tmp_path, timeout=300
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "no ground truth with this input: using --scale unit" in result.stdout
    estimated = np.loadtxt(tmp_path / "estimated.tum")
    assert len(estimated) == 40
    assert estimated[-1, 3] > 1.0  # unit steps forward (z) along the drive


def _without_pose(bag: Path, out: Path, frame: int) -> Path:
    """A copy of ``bag`` lacking the ground-truth pose of one frame."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Writer

    from visual_odom.bagtools._typestore import TYPESTORE
    from visual_odom.bus import topics

    with AnyReader([bag], default_typestore=TYPESTORE) as reader, Writer(out, version=9) as writer:
        connections = {
            c.id: writer.add_connection(
                c.topic, c.msgtype, typestore=TYPESTORE, offered_qos_profiles=c.ext.offered_qos_profiles
            )  # type: ignore[union-attr]
            for c in reader.connections
        }
        poses = 0
        for connection, log_ns, raw in reader.messages():
            if connection.topic == topics.GT_POSE.name:
                poses += 1
                if poses == frame + 1:
                    continue
            writer.write(connections[connection.id], log_ns, raw)
    return out


@pytest.mark.slow
def test_the_reference_copes_with_a_frame_without_pose(kitti_bag: Path, tmp_path: Path) -> None:
    bag = _without_pose(kitti_bag, tmp_path / "one_pose_missing", frame=5)
    result = run_cli("eval", bag, "--json", tmp_path / "metrics.json", timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "KeyError" not in result.stdout + result.stderr
    values = json.loads((tmp_path / "metrics.json").read_text())
    assert values["frames_total"] == 20 and values["frames_estimated"] == 19  # frame 5 has no truth to pair
