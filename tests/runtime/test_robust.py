"""Issue 9, as a hostile user, a careless student and a second user on the same host would try it.

Every test runs the real CLI in child processes on this session's domain: two runs on one domain,
stops by signal, silent or vanishing solutions, bad options, bags with nothing to play.
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import queue
import re
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import pytest

from conftest import KITTI_FIXTURE, run_cli, start_cli
from visual_odom.bundled import EXERCISES
from visual_odom.bus.dds import private_domain

TEMPLATE = EXERCISES / "template.py"
pytestmark = pytest.mark.slow

PRINTING_TEMPLATE = """
import WebGUI, Frequency
last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        gt = WebGUI.getGT()
        WebGUI.showEstimatedPoint(gt if gt is not None else [0, 0, 0])
        print("frame", last, flush=True)
    Frequency.tick()
"""

SILENT = """
import WebGUI, Frequency
while True:
    WebGUI.getImage()
    Frequency.tick()
"""

QUITS_AFTER_FRAMES = """
import sys, WebGUI, Frequency
from rclpy.duration import Duration
last, done = -1, 0
while done < {frames}:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        WebGUI.showEstimatedPoint([0.0, 0.0, float(done)])
        done += 1
    Frequency.tick()
sys.exit(0)
"""


def _one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    """The last line of stderr, which must be the one ``visual-odom: error:`` line."""
    assert result.returncode == 1, result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("visual-odom: error: ")]
    assert len(errors) == 1 and result.stderr.strip().splitlines()[-1] == errors[0], result.stderr
    assert "Traceback" not in result.stdout + result.stderr
    return errors[0]


@pytest.fixture(scope="module")
def fixture_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from visual_odom.bagtools import kitti_to_bag

    return kitti_to_bag(KITTI_FIXTURE, tmp_path_factory.mktemp("robust") / "kitti00_100f")


# --- isolation


def test_two_evals_on_one_domain_leave_the_reference_score_unchanged(
    fixture_bag: Path, tmp_path: Path
) -> None:
    def evaluate(name: str, *args: object) -> subprocess.CompletedProcess[str]:
        return run_cli("eval", fixture_bag, *args, "--out", tmp_path / name, timeout=300)

    results: dict[str, subprocess.CompletedProcess[str]] = {}
    beside = threading.Thread(
        target=lambda: results.update(template=evaluate("template", "--solution", TEMPLATE))
    )
    beside.start()  # the template on the same ROS_DOMAIN_ID, at the same time
    results["reference"] = evaluate("reference")
    beside.join(timeout=300)
    reference = results["reference"]
    assert reference.returncode == 0, reference.stdout + reference.stderr
    ate = float(re.search(r"ate_sim3_rmse_m\s+(\S+)", reference.stdout).group(1))  # type: ignore[union-attr]
    assert ate <= 0.15, reference.stdout  # alone: the shipped target; beside the template, unchanged
    domains = {
        name: json.loads((tmp_path / name / "run.json").read_text())["ros_domain_id"] for name in results
    }
    assert domains["reference"] != domains["template"]
    assert str(domains["reference"]) != os.environ["ROS_DOMAIN_ID"]


def _wait_for_line(process: subprocess.Popen[str], pattern: str, timeout: float = 60) -> str:
    """Read the process's stdout until a line matches (the child prints as it goes)."""
    found: list[str] = []
    done = threading.Event()

    def read() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            if re.search(pattern, line):
                found.append(line)
                done.set()
                return
        done.set()

    threading.Thread(target=read, daemon=True).start()
    assert done.wait(timeout) and found, f"no line matching {pattern!r}"
    return found[0]


def test_run_refuses_to_start_beside_another_runtime_on_its_domain(kitti_bag: Path, tmp_path: Path) -> None:
    server = start_cli("serve", "--bag", kitti_bag, "--loop", "--port", 0)
    try:
        _wait_for_line(server, r"visual-odom viewer: http://127\.0\.0\.1:\d+")
        result = run_cli("run", TEMPLATE, "--bag", kitti_bag, "--no-gui", "--out", tmp_path / "out")
        line = _one_error_line(result)
        assert (
            f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}" in line and "ROS_DOMAIN_ID=" in line.split(";")[-1]
        )
        assert not (tmp_path / "out").exists()
    finally:
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=30)


# --- stops keep their output


STOPS_AT_ONCE = 4
"""Runs stopped side by side, each on a domain of its own (one runtime per domain)."""


def test_twenty_stops_by_signal_each_keep_their_three_files(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "printing.py"
    student.write_text(PRINTING_TEMPLATE)
    domains: queue.Queue[int] = queue.Queue()
    for _ in range(STOPS_AT_ONCE):
        domains.put(private_domain())

    def stop_one(k: int) -> tuple[int, int, list[str], str] | None:
        domain = domains.get()
        try:
            out = tmp_path / f"out{k}"
            runner = start_cli(
                "run",
                student,
                "--bag",
                kitti_bag,
                "--loop",
                "--rate",
                "20",
                "--no-gui",
                "--out",
                out,
                domain=domain,
            )
            _wait_for_line(runner, r"^frame \d+")
            time.sleep(0.05 * (k % 5))  # stop at different moments of the playback
            runner.send_signal(signal.SIGTERM if k % 2 == 0 else signal.SIGINT)
            _, err = runner.communicate(timeout=60)
        finally:
            domains.put(domain)
        files = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
        kept = files == ["estimated.tum", "groundtruth.tum", "run.json"]
        if not kept or "Traceback" in err or runner.returncode < 0:
            return k, runner.returncode, files, err[-2000:]
        return None

    with concurrent.futures.ThreadPoolExecutor(STOPS_AT_ONCE) as pool:
        failures = [failure for failure in pool.map(stop_one, range(20)) if failure is not None]
    assert failures == []


# --- failures that exit non-zero


def test_a_silent_solution_makes_eval_give_up_within_a_minute(kitti_bag: Path, tmp_path: Path) -> None:
    solution = tmp_path / "silent.py"
    solution.write_text(SILENT)
    started = time.monotonic()
    result = run_cli("eval", kitti_bag, "--solution", solution, timeout=120)
    elapsed = time.monotonic() - started
    line = _one_error_line(result)
    assert "silent.py published no estimate" in line and "showEstimatedPoint" in line
    assert elapsed < 60, elapsed


STOPS_AFTER_FRAMES = """
import WebGUI, Frequency
last, done = -1, 0
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        if done < {frames}:
            WebGUI.showEstimatedPoint([0.0, 0.0, float(done)])
        done += 1
    Frequency.tick()
"""


def test_a_solution_that_stops_answering_makes_eval_give_up_after_3_timeouts(
    kitti_bag: Path, tmp_path: Path
) -> None:
    solution = tmp_path / "stops.py"
    solution.write_text(STOPS_AFTER_FRAMES.format(frames=5))
    started = time.monotonic()
    result = run_cli("eval", kitti_bag, "--solution", solution, "--frame-timeout", "2", timeout=120)
    line = _one_error_line(result)
    assert "3 frames in a row" in line and "giving up" in line, line
    assert time.monotonic() - started < 40
    assert re.search(r"frames_estimated\s+5\b", result.stdout)


def test_a_solution_that_quits_early_makes_eval_exit_1_with_the_count(
    kitti_bag: Path, tmp_path: Path
) -> None:
    solution = tmp_path / "quits.py"
    solution.write_text(QUITS_AFTER_FRAMES.format(frames=10))
    result = run_cli("eval", kitti_bag, "--solution", solution, timeout=120)
    line = _one_error_line(result)
    assert "10 of 20 frames have an estimate" in line, line
    assert re.search(r"frames_estimated\s+10\b", result.stdout)


def test_headless_run_ends_promptly_when_the_student_dies(kitti_bag: Path, tmp_path: Path) -> None:
    student = tmp_path / "quits.py"
    student.write_text(QUITS_AFTER_FRAMES.format(frames=3))
    started = time.monotonic()
    result = run_cli(
        "run", student, "--bag", kitti_bag, "--loop", "--no-gui", "--out", tmp_path / "out", timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert time.monotonic() - started < 20  # the input loops for ever: only the student's end stops it
    assert "the student code has ended" in result.stderr
    assert json.loads((tmp_path / "out" / "run.json").read_text())["frames_with_estimate"] >= 3


def _uploads_left() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("visual-odom-uploads-*")}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("serve", "--bag", "{bag}", "--port", "70000"), r"--port must be between 0 .* and 65535, got 70000"),
        (
            ("run", str(TEMPLATE), "--video", "{video}", "--fps", "nan", "--no-gui"),
            r"--fps must be a positive",
        ),
        (("run", str(TEMPLATE), "--bag", "{bag}", "--rate", "inf", "--no-gui"), r"rate must be positive"),
        (("eval", "{bag}", "--frames", "-4"), r"--frames must be a positive number of frames, got -4"),
        (("eval", "{empty_bag}"), r"holds no message on /kitti/camera/gray/left/image_raw"),
        (("run", str(TEMPLATE), "--bag", "{undecodable_bag}", "--no-gui"), r"cannot be decoded.*32FC1"),
    ],
    ids=[
        "port-70000",
        "fps-nan",
        "rate-inf",
        "frames-negative",
        "bag-without-messages",
        "undecodable-frames",
    ],
)
def test_bad_options_and_empty_inputs_are_one_line_and_exit_1(
    args: tuple[str, ...], message: str, kitti_bag: Path, video_file: Path, tmp_path: Path
) -> None:
    empty_bag = _bag_with_images(tmp_path / "empty", encoding=None)
    undecodable_bag = _bag_with_images(tmp_path / "undecodable", encoding="32FC1")
    uploads_before = _uploads_left()
    filled = [
        a.format(bag=kitti_bag, video=video_file, empty_bag=empty_bag, undecodable_bag=undecodable_bag)
        for a in args
    ]
    result = run_cli(*filled, timeout=60)
    assert re.search(message, _one_error_line(result))
    assert _uploads_left() - uploads_before == set()  # a failed start leaves no upload folder


def _bag_with_images(path: Path, encoding: str | None) -> Path:
    """A bag with the KITTI image and pose topics: no messages (``encoding=None``), or three
    frames in an encoding nobody decodes."""
    import numpy as np
    from rosbags.rosbag2 import Writer

    from visual_odom.bagtools._typestore import TYPESTORE
    from visual_odom.bus import topics

    types = TYPESTORE.types
    with Writer(path, version=9) as writer:
        images = writer.add_connection(
            topics.KITTI_IMAGE.name, topics.KITTI_IMAGE.type_name, typestore=TYPESTORE
        )
        writer.add_connection(topics.GT_POSE.name, topics.GT_POSE.type_name, typestore=TYPESTORE)
        for k in range(3 if encoding else 0):
            msg = types["sensor_msgs/msg/Image"](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="x"
                ),
                height=2,
                width=2,
                encoding=encoding,
                is_bigendian=0,
                step=8,
                data=np.zeros(16, dtype=np.uint8),
            )
            writer.write(images, k * 10**9, TYPESTORE.serialize_cdr(msg, topics.KITTI_IMAGE.type_name))
    return path


def test_serve_takes_a_rate_beyond_the_page_slider(kitti_bag: Path) -> None:
    server = start_cli("serve", "--bag", kitti_bag, "--rate", "20", "--port", 0)
    try:
        _wait_for_line(server, r"visual-odom viewer: http://")
    finally:
        server.send_signal(signal.SIGINT)
        _, err = server.communicate(timeout=30)
    assert "Traceback" not in err and server.returncode == 0, err
