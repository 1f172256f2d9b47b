from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin

from bagfactory import (
    POSE_TOPIC,
    POSE_TYPE,
    TEXT_TOPIC,
    TEXT_TYPE,
    pose_stamp_ns,
    storage_file,
    write_bag,
)
from visual_odom.bagtools import BagReader, kitti_to_bag
from visual_odom.bagtools.reader import bag_qos, profile_from_bag
from visual_odom.bus import topics
from visual_odom.errors import BagError

JAZZY_AND_MCAP = [
    pytest.param(8, StoragePlugin.SQLITE3, id="sqlite3-v8"),
    pytest.param(9, StoragePlugin.SQLITE3, id="sqlite3-v9"),
    pytest.param(9, StoragePlugin.MCAP, id="mcap-v9"),
]


@pytest.mark.parametrize(("version", "storage"), JAZZY_AND_MCAP)
@pytest.mark.parametrize("open_file", [False, True], ids=["folder", "file"])
def test_reads_jazzy_and_mcap_bags(
    tmp_path: Path, version: int, storage: StoragePlugin, open_file: bool
) -> None:
    bag = write_bag(tmp_path / "bag", version=version, storage=storage)  # type: ignore[arg-type]
    with BagReader(storage_file(bag) if open_file else bag) as reader:
        assert reader.path == bag.resolve()
        assert (reader.storage, reader.version) == (storage.name.lower(), version)
        assert (reader.start_ns, reader.end_ns) == (pose_stamp_ns(0), pose_stamp_ns(2))
        assert reader.duration_s == pytest.approx(0.2)
        assert reader.message_count == 4
        pose = reader.topics[POSE_TOPIC]
        assert (pose.msgtype, pose.count) == (POSE_TYPE, 3)
        assert pose.qos.reliability == ReliabilityPolicy.BEST_EFFORT
        assert pose.qos_text == "BEST_EFFORT, VOLATILE, KEEP_LAST 10"
        assert reader.topics[TEXT_TOPIC].count == 1
        read = [(topic.name, log_ns) for topic, log_ns, _ in reader.messages()]
        assert read == [
            (POSE_TOPIC, pose_stamp_ns(0)),
            (POSE_TOPIC, pose_stamp_ns(1)),
            (TEXT_TOPIC, pose_stamp_ns(1) + 1),
            (POSE_TOPIC, pose_stamp_ns(2)),
        ]
        heights = [
            reader.deserialize(raw, topic.msgtype).pose.position.z  # type: ignore[attr-defined]
            for topic, _, raw in reader.messages([POSE_TOPIC])
        ]
        assert heights == [0.0, 1.0, 2.0]


def test_messages_filter_by_topic_and_start(tmp_path: Path) -> None:
    with BagReader(write_bag(tmp_path / "bag")) as reader:
        read = [(t.name, ns) for t, ns, _ in reader.messages([TEXT_TOPIC, POSE_TOPIC], pose_stamp_ns(1) + 1)]
        assert read == [(TEXT_TOPIC, pose_stamp_ns(1) + 1), (POSE_TOPIC, pose_stamp_ns(2))]
        (only,) = list(reader.messages([TEXT_TOPIC]))
        assert reader.deserialize(only[2], TEXT_TYPE).data == "hello"  # type: ignore[attr-defined]


def test_topic_without_recorded_qos_gets_rclpy_default(tmp_path: Path) -> None:
    with BagReader(write_bag(tmp_path / "bag", pose_qos=())) as reader:
        pose = reader.topics[POSE_TOPIC]
    assert pose.qos == topics.RELIABLE_10
    assert pose.qos_text == "RELIABLE, VOLATILE, KEEP_LAST 10 (none recorded)"


def _recorded(history: QosHistory, depth: int, reliability: QosReliability, durability: QosDurability) -> Qos:
    infinite = QosTime(2147483647, 4294967295)  # what Humble records from Fast DDS
    return Qos(
        history,
        depth,
        reliability,
        durability,
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        False,
    )


@pytest.mark.parametrize(
    ("recorded", "history", "depth", "reliability", "durability"),
    [
        pytest.param(
            _recorded(QosHistory.UNKNOWN, 0, QosReliability.BEST_EFFORT, QosDurability.TRANSIENT_LOCAL),
            HistoryPolicy.KEEP_LAST,
            10,
            ReliabilityPolicy.BEST_EFFORT,
            DurabilityPolicy.TRANSIENT_LOCAL,
            id="humble-unknown-history",
        ),
        pytest.param(
            _recorded(QosHistory.KEEP_LAST, 5, QosReliability.UNKNOWN, QosDurability.UNKNOWN),
            HistoryPolicy.KEEP_LAST,
            5,
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
            id="unknown-policies",
        ),
        pytest.param(
            _recorded(QosHistory.KEEP_ALL, 0, QosReliability.RELIABLE, QosDurability.VOLATILE),
            HistoryPolicy.KEEP_ALL,
            0,
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
            id="keep-all",
        ),
    ],
)
def test_recorded_qos_becomes_a_publishable_profile(
    recorded: Qos,
    history: HistoryPolicy,
    depth: int,
    reliability: ReliabilityPolicy,
    durability: DurabilityPolicy,
) -> None:
    profile = profile_from_bag(recorded)
    assert (profile.history, profile.depth) == (history, depth)
    assert (profile.reliability, profile.durability) == (reliability, durability)
    assert profile.deadline.nanoseconds == 0  # recorded "infinite" durations are not carried over


def test_bag_qos_round_trips_the_project_profiles() -> None:
    for profile in (topics.RELIABLE_10, topics.BEST_EFFORT_10, topics.LATCHED_1):
        assert profile_from_bag(bag_qos(profile)) == profile


def test_humble_bag_without_message_definitions(tmp_path: Path, kitti_dir: Path) -> None:
    """Humble's .db3 has no message_definitions: messages decode with the default typestore."""
    bag = kitti_to_bag(kitti_dir, tmp_path / "humble", frames=2)
    with sqlite3.connect(storage_file(bag)) as db:
        db.execute("DROP TABLE message_definitions")
        db.execute("UPDATE schema SET schema_version = 3")
    with BagReader(bag) as reader:
        assert reader.version == 5
        (topic, _, raw), _ = list(reader.messages([topics.GT_POSE.name]))
        assert reader.deserialize(raw, topic.msgtype).header.frame_id == topics.WORLD_FRAME_ID  # type: ignore[attr-defined]


def _error(path: Path) -> str:
    with pytest.raises(BagError) as info:
        BagReader(path)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_missing_path(tmp_path: Path) -> None:
    assert "does not exist" in _error(tmp_path / "nope")


def test_folder_without_metadata(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "bag.db3").write_bytes(b"")
    assert "no metadata.yaml" in _error(tmp_path / "bag")
    assert "no metadata.yaml" in _error(tmp_path / "bag" / "bag.db3")


def test_file_that_is_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("x")
    assert "not a ROS 2 bag file" in _error(tmp_path / "notes.txt")


def test_corrupt_db3(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    storage_file(bag).write_bytes(b"this is not an sqlite database" * 100)
    assert "corrupt" in _error(bag)


def test_damaged_metadata(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert "metadata" in _error(bag)


def test_missing_topic_lists_the_bag_topics(tmp_path: Path) -> None:
    with BagReader(write_bag(tmp_path / "bag")) as reader:
        for call in (
            lambda: reader.require_topic("/camera/image", "sensor_msgs/msg/Image"),
            lambda: reader.messages(["/camera/image"]),
        ):
            with pytest.raises(BagError) as info:
                call()
            assert "no topic /camera/image" in str(info.value)
            assert f"{TEXT_TOPIC}, {POSE_TOPIC}" in str(info.value)


def test_topic_of_another_type(tmp_path: Path) -> None:
    with BagReader(write_bag(tmp_path / "bag")) as reader:
        assert reader.require_topic(POSE_TOPIC, POSE_TYPE).count == 3
        with pytest.raises(BagError, match=f"{POSE_TOPIC} .* is {POSE_TYPE}, not sensor_msgs/msg/Image"):
            reader.require_topic(POSE_TOPIC, "sensor_msgs/msg/Image")


def test_deserialize_garbage_is_a_bag_error(tmp_path: Path) -> None:
    with (
        BagReader(write_bag(tmp_path / "bag")) as reader,
        pytest.raises(BagError, match="cannot decode"),
    ):
        reader.deserialize(b"\x00\x01", POSE_TYPE)


def test_close_twice_and_read_after_close(tmp_path: Path) -> None:
    reader = BagReader(write_bag(tmp_path / "bag"))
    reader.close()
    reader.close()
    with pytest.raises(BagError):
        next(reader.messages())
