"""``visual-odom run`` end to end: HAL and ROS 2-direct files in their own process, real bags."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import SharedMemoryWatch, run_cli
from visual_odom.bundled import EXERCISES

TEMPLATES = EXERCISES

HAL_RECORDING_FRAMES = """
import json, WebGUI
seen = []
while len(seen) < {frames}:
    image = WebGUI.getImage()
    if image is None or (seen and WebGUI.getFrameIndex() == seen[-1]):
        continue
    seen.append(WebGUI.getFrameIndex())
    assert image.shape == ({height}, {width}, 3) and image.dtype.name == "uint8"
    gt = WebGUI.getGT()
    WebGUI.showEstimatedPoint(gt if gt is not None else [len(seen), 0, 0])
json.dump({{"seen": seen, "K": WebGUI.getCameraMatrix().tolist()}}, open("seen.json", "w"))
"""


def _tum(path: Path) -> np.ndarray:
    return np.loadtxt(path, ndmin=2)


@pytest.mark.slow
def test_hal_file_in_lockstep_gets_every_frame_once_and_pairs_ground_truth(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "exercise.py"
    student.write_text(HAL_RECORDING_FRAMES.format(frames=20, height=376, width=1241))
    result = run_cli("run", student, "--bag", kitti_bag, "--lockstep", "--no-gui", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    seen = json.loads((tmp_path / "seen.json").read_text())  # written in the file's own folder
    assert seen["seen"] == list(range(20))
    np.testing.assert_allclose(seen["K"], [[718.856, 0, 607.1928], [0, 718.856, 185.2157], [0, 0, 1]])
    summary = json.loads((tmp_path / "out" / "run.json").read_text())
    assert summary["frames_published"] == 20 and summary["frames_with_estimate"] == 20
    estimated, truth = _tum(tmp_path / "out" / "estimated.tum"), _tum(tmp_path / "out" / "groundtruth.tum")
    assert estimated.shape == (20, 8)
    # getGT() belongs to the frame getImage() returned: estimate == ground truth at every stamp
    np.testing.assert_allclose(estimated[:, :4], truth[:, :4], atol=1e-9)
    assert np.linalg.norm(truth[-1, 1:4]) > 1.0  # the car moved: a stale pairing would show


@pytest.mark.slow
def test_ros2_direct_template_runs_through_the_same_command(kitti_bag: Path, tmp_path: Path) -> None:
    result = run_cli(
        "run",
        TEMPLATES / "ros2_direct_template.py",
        "--bag",
        kitti_bag,
        "--lockstep",
        "--no-gui",
        "--out",
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["frames_published"] == 20 and summary["frames_with_estimate"] == 20


ROS2_DIRECT_AFTER_WEBGUI = """
import WebGUI, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PointStamped, PoseStamped
assert rclpy.ok()  # importing WebGUI initialised rclpy
rclpy.init()       # ...and a ROS 2-direct script's own init still works
node = Node("direct")
pub = node.create_publisher(PointStamped, "/webgui/estimated_point", 10)
count = 0
def on_pose(msg):
    global count
    out = PointStamped(header=msg.header)
    out.point.x, out.point.y, out.point.z = msg.pose.position.x, msg.pose.position.y, msg.pose.position.z
    pub.publish(out)
    count += 1
best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
node.create_subscription(PoseStamped, "/kitti/gt/pose", on_pose, best_effort)
import time
deadline = time.monotonic() + 60
while count < 20 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=1.0)
from rclpy.duration import Duration
assert pub.wait_for_all_acked(Duration(seconds=10))  # a script that ends on its own flushes first
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.slow
def test_ros2_direct_node_after_importing_webgui_gets_best_effort_ground_truth(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "direct.py"
    student.write_text(ROS2_DIRECT_AFTER_WEBGUI)
    result = run_cli("run", student, "--bag", kitti_bag, "--rate", "4", "--no-gui", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stdout + result.stderr
    estimated = _tum(tmp_path / "out" / "estimated.tum")
    truth = _tum(tmp_path / "out" / "groundtruth.tum")
    assert len(estimated) == 20
    np.testing.assert_allclose(estimated[:, 1:4], truth[:, 1:4], atol=1e-9)


CRASHING = """
import WebGUI
frames = 0
last = -1
while True:
    image = WebGUI.getImage()
    if image is None or WebGUI.getFrameIndex() == last:
        continue
    last = WebGUI.getFrameIndex()
    WebGUI.showEstimatedPoint([0, 0, 0])
    frames += 1
    if frames == 3:
        print("about to fail")
        raise ZeroDivisionError("student bug")
"""


@pytest.mark.slow
def test_student_exception_shows_traceback_and_runtime_keeps_serving(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "crash.py"
    student.write_text(CRASHING)
    result = run_cli("run", student, "--bag", kitti_bag, "--rate", "5", "--no-gui", "--out", tmp_path / "out")
    assert result.returncode == 1
    assert "about to fail" in result.stdout
    assert 'crash.py", line 14' in result.stdout and "ZeroDivisionError: student bug" in result.stdout
    assert "runpy" not in result.stdout  # the student's frames, not the runner's
    assert "crashed (exit code 1): ZeroDivisionError: student bug (crash.py:14)" in result.stderr
    summary = json.loads((tmp_path / "out" / "run.json").read_text())
    assert summary["frames_published"] == 20  # the source went on to the end
    assert summary["frames_with_estimate"] == 3


@pytest.mark.slow
def test_video_source_runs_the_template(video_file: Path, tmp_path: Path) -> None:
    result = run_cli(
        "run", TEMPLATES / "template.py", "--video", video_file, "--lockstep", "--no-gui", "--out", tmp_path
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["frames_published"] == 40 and summary["frames_with_estimate"] == 40
    assert summary["frames_with_ground_truth"] == 0
    assert (tmp_path / "groundtruth.tum").read_text() == ""
    assert "end of input: video kitti00_40f.mp4" in result.stderr


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda t, bag: ["run", t / "missing.py", "--bag", bag], "student file .*missing.py does not exist"),
        (lambda t, bag: ["run", t / "bad.py", "--bag", bag], r"bad.py:2: SyntaxError: .*fix the file"),
        (lambda t, bag: ["run", TEMPLATES / "template.py", "--bag", t / "nope"], "nope"),
        (
            lambda t, bag: ["run", TEMPLATES / "template.py", "--video", t / "bad.py"],
            "no video frames|cannot open",
        ),
        (
            lambda t, bag: ["run", TEMPLATES / "template.py", "--video", t / "empty.mp4"],
            "no video frames|cannot open",
        ),
        (
            lambda t, bag: ["run", TEMPLATES / "template.py", "--bag", bag, "--calib", t / "bad.py"],
            "P0|calib",
        ),
        (
            lambda t, bag: ["run", TEMPLATES / "template.py", "--bag", bag, "--rate", "0"],
            "rate must be positive",
        ),
    ],
    ids=[
        "missing-file",
        "syntax-error",
        "missing-bag",
        "not-a-video",
        "empty-video",
        "bad-calib",
        "zero-rate",
    ],
)
@pytest.mark.slow
def test_bad_input_is_one_line_and_exit_1(make_args, message: str, kitti_bag: Path, tmp_path: Path) -> None:
    import re

    (tmp_path / "bad.py").write_text("x = 1\ndef (:\n")
    (tmp_path / "empty.mp4").write_bytes(b"")
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("earlier results")
    result = run_cli(*make_args(tmp_path, kitti_bag), "--no-gui", "--out", out)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("visual-odom: error: "), result.stderr
    assert re.search(message, lines[0])
    assert "Traceback" not in result.stderr + result.stdout
    assert (out / "keep.txt").read_text() == "earlier results" and sorted(p.name for p in out.iterdir()) == [
        "keep.txt"
    ]


def _bag_with_wrong_image_type(path: Path) -> Path:
    from rosbags.rosbag2 import Writer

    from visual_odom.bagtools._typestore import TYPESTORE
    from visual_odom.bus import topics

    with Writer(path, version=9) as writer:
        connection = writer.add_connection(
            topics.KITTI_IMAGE.name, "std_msgs/msg/String", typestore=TYPESTORE
        )
        msg = TYPESTORE.types["std_msgs/msg/String"](data="not an image")
        writer.write(connection, 1, TYPESTORE.serialize_cdr(msg, "std_msgs/msg/String"))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("case", ["no-metadata", "corrupt-db3", "no-image-topic", "wrong-type"])
def test_bad_bags_are_one_line_and_exit_1(case: str, kitti_bag: Path, tmp_path: Path) -> None:
    import re
    import shutil

    from bagfactory import write_bag

    bag = tmp_path / case
    if case == "no-metadata":
        bag.mkdir()
        expected = "metadata.yaml"
    elif case == "corrupt-db3":
        shutil.copytree(kitti_bag, bag)
        (db3,) = bag.glob("*.db3")
        db3.write_bytes(b"this is no sqlite database" * 100)
        expected = "corrupt|cannot read|not a"
    elif case == "no-image-topic":
        write_bag(bag)
        expected = r"/kitti/camera/gray/left/image_raw.*/chatter|/chatter.*/kitti/camera/gray/left/image_raw"
    else:
        _bag_with_wrong_image_type(bag)
        expected = "std_msgs/msg/String"
    result = run_cli("run", TEMPLATES / "template.py", "--bag", bag, "--no-gui")
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("visual-odom: error: "), result.stderr
    assert re.search(expected, lines[0]), lines[0]
    assert "Traceback" not in result.stderr + result.stdout


def _processes_running(path: Path) -> list[int]:
    """PIDs whose command line names ``path``."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and str(path) in (proc / "cmdline").read_bytes().decode(errors="replace"):
                found.append(int(proc.name))
        except OSError:
            pass
    return found


@pytest.mark.slow
def test_sigterm_stops_everything_and_leaves_no_process(kitti_bag: Path, tmp_path: Path, ros_node) -> None:  # type: ignore[no-untyped-def]
    from conftest import start_cli, stop_cli

    student = tmp_path / "forever.py"
    student.write_text((TEMPLATES / "template.py").read_text())
    import threading

    from geometry_msgs.msg import PointStamped

    estimating = threading.Event()
    ros_node.create_subscription(PointStamped, "/webgui/estimated_point", lambda _: estimating.set(), 10)
    runner = start_cli("run", student, "--bag", kitti_bag, "--loop", "--no-gui", "--out", tmp_path / "out")
    try:
        assert estimating.wait(timeout=30)
        assert len(set(_processes_running(student)) - {runner.pid}) == 1  # the student's own process
    finally:
        code, _, err = stop_cli(runner)
    assert code == 130, err
    assert set(_processes_running(student)) - {runner.pid} == set()
    assert json.loads((tmp_path / "out" / "run.json").read_text())["frames_published"] > 0  # nothing lost


@pytest.mark.slow
def test_importing_the_hal_only_initialises_rclpy() -> None:
    import subprocess
    import sys

    script = (
        "import WebGUI, Frequency, rclpy, visual_odom.hal as hal\n"
        "assert rclpy.ok() and hal._client is None\n"
        "print('ok')\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr


@pytest.mark.slow
def test_video_without_calibration_gets_estimated_intrinsics(video_file: Path, tmp_path: Path) -> None:
    student = tmp_path / "k.py"
    student.write_text(
        "import json, WebGUI\njson.dump(WebGUI.getCameraMatrix().tolist(), open('k.json', 'w'))\n"
    )
    result = run_cli("run", student, "--video", video_file, "--rate", "10", "--no-gui")
    assert result.returncode == 0, result.stdout + result.stderr
    k = np.array(json.loads((tmp_path / "k.json").read_text()))
    assert k[0, 2] == pytest.approx(1239 / 2) and k[1, 2] == pytest.approx(375 / 2)
    assert k[0, 0] == pytest.approx(1240 / (2 * np.tan(np.radians(30))), rel=1e-6) and k[0, 0] == k[1, 1]


LOGGING_STUDENT = """
import time, WebGUI
log, last = open("frames.txt", "w", buffering=1), -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        log.write(f"{round(WebGUI.getImageStamp() * 1e9)}\\n")
        time.sleep(0.02)  # some work: frames that do not wait for it get skipped
        WebGUI.showEstimatedPoint([0, 0, 0])
"""


def _logged_stamps(path: Path) -> list[int]:
    return [int(line) for line in path.read_text().split()] if path.exists() else []


@pytest.mark.slow
def test_lockstep_holds_every_frame_on_every_pass_of_a_loop(kitti_bag: Path, tmp_path: Path) -> None:
    from conftest import start_cli, stop_cli, wait_until

    student = tmp_path / "logger.py"
    student.write_text(LOGGING_STUDENT)
    runner = start_cli("run", student, "--bag", kitti_bag, "--lockstep", "--loop", "--no-gui")
    try:
        assert wait_until(lambda: len(_logged_stamps(tmp_path / "frames.txt")) >= 50, timeout=60)
    finally:
        stop_cli(runner)
    stamps = _logged_stamps(tmp_path / "frames.txt")
    one_pass = sorted(set(stamps))
    assert len(one_pass) == 20
    assert stamps == (one_pass * 5)[: len(stamps)]  # no frame skipped on the second and third pass


@pytest.mark.slow
def test_a_killed_runtime_leaves_no_student_behind(kitti_bag: Path, tmp_path: Path) -> None:
    from conftest import start_cli, wait_until

    student = tmp_path / "orphan.py"
    student.write_text(LOGGING_STUDENT)
    runner = start_cli("run", student, "--bag", kitti_bag, "--loop", "--no-gui")
    try:
        assert wait_until(lambda: len(set(_processes_running(student)) - {runner.pid}) == 1, timeout=30)
    finally:
        runner.kill()  # SIGKILL: no chance to clean up
        runner.communicate(timeout=30)
    assert wait_until(lambda: not _processes_running(student), timeout=10)


SELF_KILLING_STUDENT = """
import os, signal, time, WebGUI

last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        WebGUI.showEstimatedPoint([last, 0, 0])
        if last == 2:
            time.sleep(0.5)  # the test's watch samples every 0.1 s
            os.kill(os.getpid(), signal.SIGKILL)  # no chance to clean up, as a C++ crash
"""


@pytest.mark.slow
def test_a_killed_student_leaves_no_shared_memory_behind(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "killed.py"
    student.write_text(SELF_KILLING_STUDENT)
    with SharedMemoryWatch(str(tmp_path)) as watch:
        result = run_cli("run", student, "--bag", kitti_bag, "--lockstep", "--no-gui")
    assert result.returncode == 1
    assert "killed.py crashed (killed by SIGKILL)" in result.stderr
    students = [segments for command, segments in watch.seen_by.items() if "student_main" in command]
    assert students and all(students)  # the watch saw the student's own segments
    assert watch.left_behind() == []  # the runtime removed what the killed process left
