from __future__ import annotations

import sqlite3
from pathlib import Path

import cv2
import numpy as np
import pytest
from rclpy.qos import ReliabilityPolicy
from ruamel.yaml import YAML

from bagfactory import copy_sequence, storage_file
from visual_odom.bagtools import BagReader, kitti_to_bag
from visual_odom.bagtools.kitti import read_kitti_times
from visual_odom.bus import topics
from visual_odom.calibration import KITTI_EXERCISE_INTRINSICS
from visual_odom.errors import BagError, KittiError
from visual_odom.trajectory.files import read_kitti

FRAMES = 10


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory, kitti_dir: Path) -> Path:
    out = tmp_path_factory.mktemp("kitti2bag") / "kitti00"
    assert kitti_to_bag(kitti_dir, out, frames=FRAMES) == out
    return out


def _read(bag: Path, topic: topics.Topic) -> list[tuple[int, object]]:
    with BagReader(bag) as reader:
        return [(ns, reader.deserialize(raw, t.msgtype)) for t, ns, raw in reader.messages([topic.name])]


def _stamp_ns(msg: object) -> int:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_topics_counts_and_recorded_qos(bag: Path) -> None:
    with BagReader(bag) as reader:
        assert (reader.storage, reader.version, reader.message_count) == ("sqlite3", 5, 3 * FRAMES)
        for topic in (topics.KITTI_IMAGE, topics.KITTI_CAMERA_INFO, topics.GT_POSE):
            assert reader.require_topic(topic.name, topic.type_name).count == FRAMES
        assert reader.topics[topics.GT_POSE.name].qos.reliability == ReliabilityPolicy.BEST_EFFORT
        assert reader.topics[topics.GT_POSE.name].qos.depth == 10
        assert reader.topics[topics.KITTI_IMAGE.name].qos == topics.RELIABLE_10
        assert reader.topics[topics.KITTI_CAMERA_INFO.name].qos == topics.RELIABLE_10


def test_stamps_are_times_txt_in_header_and_log_time(bag: Path, kitti_dir: Path) -> None:
    expected = [round(t * 1e9) for t in read_kitti_times(kitti_dir / "times.txt")[:FRAMES]]
    assert expected[0] == 0 and expected[1] == 103_735_900
    for topic in (topics.KITTI_IMAGE, topics.KITTI_CAMERA_INFO, topics.GT_POSE):
        messages = _read(bag, topic)
        assert [ns for ns, _ in messages] == expected
        assert [_stamp_ns(msg) for _, msg in messages] == expected


def test_images_are_the_pngs(bag: Path, kitti_dir: Path) -> None:
    messages = _read(bag, topics.KITTI_IMAGE)
    for k, (_, msg) in enumerate(messages):
        png = cv2.imread(str(kitti_dir / "image_0" / f"{k:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert (msg.encoding, msg.header.frame_id) == ("mono8", topics.CAMERA_FRAME_ID)  # type: ignore[attr-defined]
        assert (msg.height, msg.width, msg.step) == (376, 1241, 1241)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(np.asarray(msg.data).reshape(376, 1241), png)  # type: ignore[attr-defined]


def test_ground_truth_is_the_kitti_pose(bag: Path, kitti_dir: Path) -> None:
    poses = read_kitti(kitti_dir / "poses.txt")[:, :3, :][:FRAMES]
    messages = _read(bag, topics.GT_POSE)
    assert abs(poses[FRAMES - 1, 2, 3]) > 5  # the car has moved forward (z) by then
    for pose, (_, msg) in zip(poses, messages, strict=True):
        assert msg.header.frame_id == topics.WORLD_FRAME_ID  # type: ignore[attr-defined]
        p, q = msg.pose.position, msg.pose.orientation  # type: ignore[attr-defined]
        np.testing.assert_allclose([p.x, p.y, p.z], pose[:, 3], atol=1e-12)
        assert q.w >= 0 and np.hypot(np.hypot(q.x, q.y), np.hypot(q.z, q.w)) == pytest.approx(1.0)
        np.testing.assert_allclose(_rotation(q.x, q.y, q.z, q.w), pose[:, :3], atol=1e-5)


def test_camera_info_is_p0(bag: Path) -> None:
    (_, msg), *_ = _read(bag, topics.KITTI_CAMERA_INFO)
    assert (msg.width, msg.height, msg.distortion_model) == (1241, 376, "plumb_bob")  # type: ignore[attr-defined]
    assert msg.header.frame_id == topics.CAMERA_FRAME_ID  # type: ignore[attr-defined]
    np.testing.assert_array_equal(msg.d, np.zeros(5))  # type: ignore[attr-defined]
    k = KITTI_EXERCISE_INTRINSICS.matrix
    np.testing.assert_allclose(np.reshape(msg.k, (3, 3)), k)  # type: ignore[attr-defined]
    np.testing.assert_allclose(np.reshape(msg.p, (3, 4)), np.hstack([k, np.zeros((3, 1))]))  # type: ignore[attr-defined]
    np.testing.assert_array_equal(msg.r, np.eye(3).reshape(9))  # type: ignore[attr-defined]


def test_metadata_is_what_humble_reads(bag: Path) -> None:
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (info["version"], info["storage_identifier"]) == (5, "sqlite3")
    assert not {"ros_distro", "custom_data"} & info.keys()
    assert info["files"][0]["message_count"] == 3 * FRAMES
    offered = {}
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert "type_description_hash" not in meta
        assert isinstance(meta["offered_qos_profiles"], str)  # Humble's form: YAML in a string
        offered[meta["name"]] = YAML(typ="safe").load(meta["offered_qos_profiles"])
    # Humble's integer enums: reliability 1 RELIABLE, 2 BEST_EFFORT; history 1 KEEP_LAST.
    assert offered[topics.GT_POSE.name][0]["reliability"] == 2
    assert offered[topics.KITTI_IMAGE.name][0]["reliability"] == 1
    assert offered[topics.GT_POSE.name][0]["history"] == 1
    assert offered[topics.GT_POSE.name][0]["depth"] == 10
    with sqlite3.connect(storage_file(bag)) as db:
        assert db.execute("SELECT metadata_version FROM metadata").fetchall() == [(5,)]


def test_frames_beyond_the_sequence_converts_all(tmp_path: Path, kitti_dir: Path) -> None:
    seq = copy_sequence(kitti_dir, tmp_path / "seq", 3)
    for frames in (None, 50):
        with BagReader(kitti_to_bag(seq, tmp_path / f"bag{frames}", frames=frames)) as reader:
            assert reader.topics[topics.KITTI_IMAGE.name].count == 3


def test_read_kitti_files(kitti_dir: Path) -> None:
    poses = read_kitti(kitti_dir / "poses.txt")[:, :3, :]
    times = read_kitti_times(kitti_dir / "times.txt")
    assert poses.shape == (100, 3, 4) and times.shape == (100,)
    assert poses[1, 2, 3] == pytest.approx(0.8586941)
    assert times[1] == pytest.approx(0.1037359)


def _kitti_error(seq: Path, out: Path, frames: int | None = 2) -> str:
    with pytest.raises(KittiError) as info:
        kitti_to_bag(seq, out, frames=frames)
    assert not out.exists()
    assert "\n" not in str(info.value)
    return str(info.value)


def test_missing_image_folder(tmp_path: Path, kitti_dir: Path) -> None:
    seq = copy_sequence(kitti_dir, tmp_path / "seq", 2)
    (seq / "image_0").rename(seq / "image_2")
    assert "no image_0/" in _kitti_error(seq, tmp_path / "bag")


def test_poses_and_times_count_mismatch(tmp_path: Path, kitti_dir: Path) -> None:
    seq = copy_sequence(kitti_dir, tmp_path / "seq", 3)
    (seq / "poses.txt").write_text("\n".join((seq / "poses.txt").read_text().splitlines()[:2]))
    assert "times.txt 3 lines and poses.txt 2 lines" in _kitti_error(seq, tmp_path / "bag")


def test_missing_p0_line(tmp_path: Path, kitti_dir: Path) -> None:
    seq = copy_sequence(kitti_dir, tmp_path / "seq", 2)
    (seq / "calib.txt").write_text("P1: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    assert "no 'P0:' line" in _kitti_error(seq, tmp_path / "bag")


def test_malformed_poses(tmp_path: Path, kitti_dir: Path) -> None:
    seq = copy_sequence(kitti_dir, tmp_path / "seq", 2)
    (seq / "poses.txt").write_text("1 0 0 0\n1 0 0 0\n")
    assert "poses.txt:1: expected 12 numbers" in _kitti_error(seq, tmp_path / "bag")


def test_undecodable_png_leaves_no_partial_bag(tmp_path: Path, kitti_dir: Path) -> None:
    seq = copy_sequence(kitti_dir, tmp_path / "seq", 3)
    (seq / "image_0" / "000002.png").write_bytes(b"not a png")
    assert "cannot decode" in _kitti_error(seq, tmp_path / "bag", frames=None)


def test_bad_frames_and_existing_output(tmp_path: Path, kitti_dir: Path) -> None:
    assert "positive" in _kitti_error(kitti_dir, tmp_path / "bag", frames=0)
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="exists already"):
        kitti_to_bag(kitti_dir, tmp_path / "taken", frames=1)
    assert (tmp_path / "taken").is_dir()


@pytest.mark.slow
def test_a_killed_conversion_leaves_no_bag_to_refuse(tmp_path: Path, kitti_dir: Path) -> None:
    import signal
    import subprocess
    import sys

    from conftest import run_cli, wait_until

    out = tmp_path / "bag"
    child = subprocess.Popen([sys.executable, "-m", "visual_odom.cli", "kitti2bag", kitti_dir, out])
    try:
        assert wait_until(lambda: any(tmp_path.glob(".bag.partial-*/*.db3")), timeout=30)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    assert not out.exists()  # nothing half-written under the name the user gave
    result = run_cli("kitti2bag", kitti_dir, out, "--frames", "5")
    assert result.returncode == 0, result.stderr
    assert (out / "metadata.yaml").is_file()
