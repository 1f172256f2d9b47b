"""What goes out on the bus: ``play`` with recorded QoS, and every topic of a running exercise."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from conftest import run_cli, start_cli, stop_cli, wait_until
from visual_odom.bundled import EXERCISES
from visual_odom.bus import topics
from visual_odom.types import stamp_to_ns


def _offered(node, name: str) -> dict[str, tuple[str, ReliabilityPolicy, DurabilityPolicy]]:  # type: ignore[no-untyped-def]
    """What each publisher offers (DDS discovery carries no history depth)."""
    return {
        info.node_name: (info.topic_type, info.qos_profile.reliability, info.qos_profile.durability)
        for info in node.get_publishers_info_by_topic(name)
    }


@pytest.mark.slow
def test_play_publishes_recorded_qos_and_every_message(kitti_bag: Path, ros_node) -> None:  # type: ignore[no-untyped-def]
    received: dict[str, set[int]] = {"image": set(), "gt": set(), "gt_reliable": set()}
    done = threading.Condition()

    def keep(key: str):  # type: ignore[no-untyped-def]
        def callback(msg) -> None:  # type: ignore[no-untyped-def]
            with done:
                received[key].add(stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec))
                done.notify_all()

        return callback

    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    ros_node.create_subscription(Image, topics.KITTI_IMAGE.name, keep("image"), best_effort)
    ros_node.create_subscription(PoseStamped, topics.GT_POSE.name, keep("gt"), best_effort)
    ros_node.create_subscription(PoseStamped, topics.GT_POSE.name, keep("gt_reliable"), QoSProfile(depth=10))
    player = start_cli("play", kitti_bag, "--rate", "5", "--loop")
    try:
        with done:  # a whole pass of the loop, whenever discovery let us join
            assert done.wait_for(
                lambda: len(received["image"]) == 20 and len(received["gt"]) == 20, timeout=60
            )
        offered_gt = _offered(ros_node, topics.GT_POSE.name)
        assert list(offered_gt.values()) == [
            ("geometry_msgs/msg/PoseStamped", ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
        ]
        assert next(iter(_offered(ros_node, topics.KITTI_IMAGE.name).values()))[:2] == (
            "sensor_msgs/msg/Image",
            ReliabilityPolicy.RELIABLE,
        )
        assert received["gt_reliable"] == set()  # as with a real KITTI bag: RELIABLE gets nothing
        assert received["gt"] == received["image"]
    finally:
        code, _, err = stop_cli(player)
    assert code in (0, 130), err


@pytest.mark.slow
def test_every_topic_of_a_running_exercise_has_its_type_and_qos(kitti_bag: Path, ros_node) -> None:  # type: ignore[no-untyped-def]
    # --loop: the run lasts until we stop it, however long discovery takes here
    runner = start_cli("run", EXERCISES / "template.py", "--bag", kitti_bag, "--loop", "--no-gui")
    expected = {
        topics.IMAGE_RAW.name: (
            "sensor_msgs/msg/Image",
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
        ),
        topics.CAMERA_INFO.name: (
            "sensor_msgs/msg/CameraInfo",
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.TRANSIENT_LOCAL,
        ),
        topics.GT_POSE.name: (
            "geometry_msgs/msg/PoseStamped",
            ReliabilityPolicy.BEST_EFFORT,
            DurabilityPolicy.VOLATILE,
        ),
        topics.KITTI_IMAGE.name: (
            "sensor_msgs/msg/Image",
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
        ),
        topics.ESTIMATED_POINT.name: (
            "geometry_msgs/msg/PointStamped",
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
        ),
        topics.IMAGE_DEBUG.name: (
            "sensor_msgs/msg/Image",
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
        ),
        topics.LOOP_RATE.name: (
            "std_msgs/msg/Float32",
            ReliabilityPolicy.RELIABLE,
            DurabilityPolicy.VOLATILE,
        ),
    }
    try:
        assert wait_until(lambda: all(_offered(ros_node, name) for name in expected), timeout=30)
        for name, offered in expected.items():
            assert set(_offered(ros_node, name).values()) == {offered}, (name, _offered(ros_node, name))
    finally:
        code, _, err = stop_cli(runner)
    assert code == 130, err
    assert "interrupted" in err


@pytest.mark.slow
def test_info_lists_topics_types_counts_and_qos(kitti_bag: Path) -> None:
    result = run_cli("info", kitti_bag)
    assert result.returncode == 0, result.stderr
    for text in (
        topics.KITTI_IMAGE.name,
        topics.GT_POSE.name,
        "geometry_msgs/msg/PoseStamped",
        "BEST_EFFORT",
        "20",
    ):
        assert text in result.stdout


@pytest.mark.slow
def test_a_node_whose_qos_cannot_match_is_named_once_and_a_matching_one_never(
    kitti_bag: Path,
    ros_node,  # type: ignore[no-untyped-def]
) -> None:
    """rclpy's QoS warnings are off on the runtime's topics (an executor cost); the graph check
    that stands in for them must name the mismatch, as a student's C++ node would not."""
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import CameraInfo

    from conftest import Cli, free_port

    server = Cli("serve", "--bag", kitti_bag, "--loop", "--port", free_port())
    try:
        server.url()
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        ros_node.create_publisher(PointStamped, topics.ESTIMATED_POINT.name, best_effort)
        server.wait_for(
            rf"node /test_probe publishes {topics.ESTIMATED_POINT.name} with a QoS that cannot match "
            r"the runtime's \(Best effort publisher and reliable subscription\), so nothing gets through"
        )
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        ros_node.create_subscription(Image, topics.IMAGE_RAW.name, lambda _: None, latched)
        ros_node.create_subscription(
            CameraInfo, topics.CAMERA_INFO.name, lambda _: None, topics.CAMERA_INFO.qos
        )
        server.wait_for(rf"node /test_probe subscribes to {topics.IMAGE_RAW.name} with a QoS")
    finally:
        server.stop()
    said = "".join(server.output)
    assert said.count(f"publishes {topics.ESTIMATED_POINT.name} with a QoS") == 1  # once, not every 0.5 s
    assert f"{topics.CAMERA_INFO.name} with a QoS" not in said
