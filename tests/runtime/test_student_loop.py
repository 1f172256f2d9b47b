"""The student's loop in the runtime: Run from the start, rewind alone, restart alone, stop, and
the words for each way a student process ends. Real rclpy, real bags, real student processes."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

import pytest

from conftest import wait_until
from visual_odom.bus import topics
from visual_odom.runtime.controls import describe_student
from visual_odom.runtime.runtime import Runtime
from visual_odom.runtime.student import StudentProcess
from visual_odom.sources import open_source

LOGGER = """
import os, WebGUI
log, last = open("frames.txt", "a", buffering=1), None
while True:
    image = WebGUI.getImage()
    if image is not None and (WebGUI.getFrameIndex(), WebGUI.getImageStamp()) != last:
        last = (WebGUI.getFrameIndex(), WebGUI.getImageStamp())
        log.write(f"{os.getpid()} {WebGUI.getFrameIndex()}\\n")
        WebGUI.showEstimatedPoint(WebGUI.getGT())
"""


def _lines(path: Path) -> list[tuple[int, int]]:
    if not path.exists():
        return []
    return [(int(pid), int(k)) for pid, k in (line.split() for line in path.read_text().splitlines() if line)]


@pytest.mark.slow
def test_run_from_start_rewind_and_restart_each_leave_a_consistent_state(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "logger.py"
    student.write_text(LOGGER)
    log = tmp_path / "frames.txt"
    runtime = Runtime(open_source(bag=kitti_bag), rate=0.5, student_path=student, hold_timeout_s=30)
    console: list[str] = []
    runtime.add_console_listener(console.append)
    try:
        runtime.start()
        assert any("run 1: bag kitti00_20f from frame 0, 1241×376, fx 718.9" in line for line in console)
        assert wait_until(lambda: len(_lines(log)) >= 6, timeout=30)
        first_pid, first_frame = _lines(log)[0]
        assert first_frame == 0  # held until the student listened: frame 0 was not lost

        # rewind alone: the same process goes on, and getFrameIndex() says 0 again
        runtime.restart_source()
        assert wait_until(lambda: _lines(log)[-1][1] < 3 and len(_lines(log)) > 6, timeout=30)
        assert {pid for pid, _ in _lines(log)} == {first_pid}
        assert any("your code keeps running with its state" in line for line in console)

        # Run from the start: a new process, from frame 0, nothing recorded from before
        before = runtime.recorder.summary()["frames_published"]
        runtime.run_from_start()
        assert runtime.source_status().run == 2
        assert runtime.recorder.summary()["frames_published"] < before  # forgotten
        assert wait_until(lambda: _lines(log)[-1][0] != first_pid, timeout=30)
        second = [k for pid, k in _lines(log) if pid != first_pid]
        assert second[0] == 0
        assert wait_until(lambda: runtime.recorder.summary()["frames_published"] >= 8, timeout=30)
        assert runtime.recorder.summary()["frames_skipped"] == 0

        # the student alone: it starts at the source's frame, and getFrameIndex() says which
        runtime.pause()
        at = runtime.source_status().frame_index
        runtime.restart_student()
        pids = {pid for pid, _ in _lines(log)}
        listening = (topics.IMAGE_RAW.name, topics.FRAME_NUMBER.name)  # getFrameIndex() reads the latter
        assert wait_until(lambda: all(runtime.node.count_subscribers(t) >= 1 for t in listening), timeout=30)
        runtime.resume()
        assert wait_until(lambda: {pid for pid, _ in _lines(log)} - pids, timeout=30)
        third = [k for pid, k in _lines(log) if pid not in pids]
        assert third[0] >= at > 0
        assert runtime.student_status().state == "running"

        runtime.stop_student()
        status = runtime.student_status()
        assert status.state == "stopped" and describe_student(status) == "stopped by you"
        assert any("stopped by you" in line for line in console)
    finally:
        runtime.close()


def _ended(tmp_path: Path, code: str, kill: bool = False) -> tuple[str, list[str]]:
    path = tmp_path / "student.py"
    path.write_text(code)
    lines: list[str] = []
    exited = threading.Event()
    process = StudentProcess(path, lines.append, lambda status: exited.set())
    try:
        process.start()
        if kill:
            assert wait_until(lambda: any("ready" in line for line in lines), timeout=30)
            os.killpg(process._process.pid, signal.SIGKILL)  # type: ignore[union-attr]
        assert exited.wait(timeout=30)
        return describe_student(process.status()), lines
    finally:
        process.close()


def test_the_words_for_each_way_a_student_process_ends(tmp_path: Path) -> None:
    words, _ = _ended(tmp_path, "print('done')\n")
    assert words == "finished (exit 0)"
    words, lines = _ended(tmp_path, "import math\n\ndef f():\n    return 1 / 0\n\nf()\n")
    assert words == "crashed (exit code 1): ZeroDivisionError: division by zero (student.py:4)"
    assert any('student.py", line 4' in line for line in lines)  # the traceback, in the console
    words, _ = _ended(tmp_path, "import no_such_module_here\n")
    assert words.startswith(
        "crashed (exit code 1): ModuleNotFoundError: No module named 'no_such_module_here'"
    )
    assert words.endswith("(student.py:1)")
    words, _ = _ended(tmp_path, "import time\nprint('ready', flush=True)\ntime.sleep(60)\n", kill=True)
    assert words == "crashed (killed by SIGKILL)"
    words, _ = _ended(tmp_path, "raise SystemExit(3)\n")
    assert words == "crashed (exit code 3)"


def test_a_file_that_does_not_compile_could_not_start(tmp_path: Path) -> None:
    from visual_odom.errors import StudentCodeError

    path = tmp_path / "student.py"
    path.write_text("x = 1\n\ndef (:\n")
    process = StudentProcess(path, print)
    try:
        with pytest.raises(StudentCodeError):
            process.start()
        words = describe_student(process.status())
        assert words.startswith("could not start: student.py:3: SyntaxError: ")
    finally:
        process.close()


TICKING = """
import time
k = 0
while True:
    print(k, flush=True)
    k += 1
    time.sleep(0.05)
"""


@pytest.mark.slow
def test_a_run_started_from_a_thread_that_ends_goes_on(tmp_path: Path) -> None:
    """The viewer's upload starts a run from a thread that ends a moment later: the run must not
    end with it (Linux's parent-death signal follows the thread that made the process)."""
    student = tmp_path / "ticking.py"
    student.write_text(TICKING)
    lines: list[str] = []
    process = StudentProcess(student, lines.append)
    try:
        # the first line comes once the student set its parent-death signal, before its file runs
        starter = threading.Thread(target=lambda: (process.start(), wait_until(lambda: lines, timeout=30)))
        starter.start()
        starter.join()
        printed = len(lines)
        assert printed > 0
        assert wait_until(lambda: len(lines) >= printed + 5, timeout=30), lines
        assert process.running
    finally:
        process.close()
