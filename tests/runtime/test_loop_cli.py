"""The student's loop through the real CLI: nothing starts before someone listens, the truth of a
frame is there when the frame arrives, skipped frames are counted, crashes are described."""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import pytest

from conftest import KITTI_FIXTURE, Cli, free_port, run_cli
from visual_odom.bagtools import kitti_to_bag
from visual_odom.bus import topics
from visual_odom.types import stamp_to_ns


@pytest.mark.slow
def test_a_late_ros2_node_gets_frame_0_and_finds_each_frames_truth_when_it_arrives(
    tmp_path: Path,
    ros_node,  # type: ignore[no-untyped-def]
) -> None:
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    frames = 60
    bag = kitti_to_bag(KITTI_FIXTURE, tmp_path / "bag", frames=frames)
    # at the recorded rate: frame k's truth leads it by a frame period (100 ms)
    server = Cli("serve", "--bag", bag, "--port", free_port())
    try:
        server.wait_for(r"run 1: bag bag from frame 0")
        time.sleep(3.0)  # the scenario itself: a node started 3 s after serve (no wait for an event)
        truth: set[int] = set()
        received: list[int] = []
        found: list[bool] = []
        done = threading.Event()

        def on_image(msg: Image) -> None:  # looks the truth up the moment its frame arrives
            stamp = stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
            received.append(stamp)
            found.append(stamp in truth)
            if len(received) == frames:
                done.set()

        def on_truth(msg: PoseStamped) -> None:
            truth.add(stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec))

        # the image subscription first: an executor that takes both at once runs it first
        ros_node.create_subscription(Image, topics.IMAGE_RAW.name, on_image, 10)
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        ros_node.create_subscription(PoseStamped, topics.GT_POSE.name, on_truth, best_effort)
        assert done.wait(timeout=60), f"{len(received)} of {frames} frames"
    finally:
        code = server.stop()
    assert received[0] == 0  # frame 0 (KITTI's first stamp is 0 s): nothing went out before we listened
    assert received == sorted(received) and len(set(received)) == frames
    missing = [k for k, ok in enumerate(found) if not ok]
    assert not missing, (
        f"truth missing at frames {missing} (arrived later: {[received[k] in truth for k in missing]})"
    )
    assert code in (0, 130)


SLOW = """
import time, WebGUI
last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        time.sleep(0.3)
        WebGUI.showEstimatedPoint(WebGUI.getGT())
"""


@pytest.mark.slow
def test_a_slow_student_headless_is_told_how_many_frames_it_skipped(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "slow.py"
    student.write_text(SLOW)
    result = run_cli("run", student, "--bag", kitti_bag, "--rate", "2", "--no-gui")
    assert result.returncode == 0, result.stderr
    match = re.search(r"the student skipped (\d+) of 20 frames \((\d+) %\).*--lockstep", result.stderr)
    assert match is not None, result.stderr
    assert int(match.group(1)) >= 10
    result = run_cli("run", student, "--bag", kitti_bag, "--lockstep", "--no-gui")
    assert result.returncode == 0 and "the student skipped no frame" in result.stderr, result.stderr


@pytest.mark.slow
def test_serve_with_no_wait_plays_at_once(kitti_bag: Path, tmp_path: Path) -> None:
    server = Cli("serve", "--bag", kitti_bag, "--rate", "4", "--no-wait", "--port", free_port())
    try:
        server.wait_for(r"end of input: bag kitti00_20f", timeout=60)  # nobody listened
    finally:
        server.stop()


STUCK = """
import time, WebGUI
last, answered = -1, 0
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        WebGUI.showEstimatedPoint(WebGUI.getGT())
        answered += 1
        while answered == 3:  # the student's bug: a loop that never ends
            time.sleep(0.1)
"""


@pytest.mark.slow
def test_a_stuck_loop_reads_running_no_estimate_for_n_s(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "stuck.py"
    student.write_text(STUCK)
    runner = Cli("run", student, "--bag", kitti_bag, "--loop", "--no-gui")
    try:
        line = runner.wait_for(r"student code stuck\.py running, no estimate for \d+ s: frames keep coming")
    finally:
        runner.stop()
    assert int(re.search(r"for (\d+) s", line).group(1)) >= 3  # type: ignore[union-attr]
