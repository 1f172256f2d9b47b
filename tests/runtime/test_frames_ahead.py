"""Lockstep with a frame sent ahead (``eval``, ``grade``): a HAL student gets the next frame while
it works on the last, and sees exactly what lockstep without it shows; a ROS 2-direct node is
still held frame by frame. Real rclpy, a real bag, real student processes."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from visual_odom.bundled import EXERCISES
from visual_odom.hal import FRAMES_AHEAD_ENV
from visual_odom.runtime.recorder import Recorder
from visual_odom.runtime.runtime import Runtime
from visual_odom.sources import open_source

pytestmark = pytest.mark.slow

DROPPED = (3, 18)
"""Frames the student below gives no estimate: one mid-pass, and the one before the last, which
is still unanswered when the last goes out."""

# Takes 0.1 s a frame, asks for each frame twice, and drops DROPPED (as a solution that drops a
# frame it cannot track): lockstep without frames ahead shows it a dropped frame until the runtime
# goes on without its estimate, and each frame once, in order.
HAL_SEEING_FRAMES = """
import json, time, WebGUI
seen, again = [], []
while len(seen) < 20:
    image = WebGUI.getImage()
    if image is None or (seen and WebGUI.getFrameIndex() == seen[-1]):
        continue
    seen.append(WebGUI.getFrameIndex())
    WebGUI.getImage()
    again.append(WebGUI.getFrameIndex())
    json.dump({"seen": seen, "again": again}, open("seen.json", "w"))  # before the last estimate ends the run
    time.sleep(0.1)
    if seen[-1] not in (3, 18):
        WebGUI.showEstimatedPoint(WebGUI.getGT())
"""


def _run(bag: Path, student: Path, frames_ahead: int, *, told_ahead: bool = False) -> Recorder:
    """``student`` in lockstep with ``frames_ahead``; ``told_ahead``: its HAL is told frames may come
    ahead whatever the runtime does (as when the handshake missed it)."""
    runtime = Runtime(
        open_source(bag=bag),
        lockstep=True,
        student_path=student,
        lockstep_timeout_s=2.0,
        frames_ahead=frames_ahead,
    )
    if told_ahead:
        assert runtime.student is not None
        runtime.student.env[FRAMES_AHEAD_ENV] = "1"
    try:
        runtime.start()
        assert runtime.playback.finished.wait(timeout=90)
        runtime.wait_for_estimate_of_last_frame(5.0)
    finally:
        runtime.close()
    return runtime.recorder


def _sent_before_the_last_estimate(recorder: Recorder) -> list[bool]:
    """For each frame after the first two: did it go out before the frame before it had its estimate?"""
    stamps = list(recorder.published_at)
    return [
        recorder.published_at[stamp] < recorder.estimated_at[before]
        for before, stamp in itertools.pairwise(stamps[1:])
        if before in recorder.estimated_at
    ]


@pytest.mark.parametrize("frames_ahead", [1, 0], ids=["sent ahead", "held, though told ahead"])
def test_a_hal_student_taking_frames_in_order_sees_what_lockstep_shows(
    frames_ahead: int, kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "exercise.py"
    student.write_text(HAL_SEEING_FRAMES)
    recorder = _run(kitti_bag, student, frames_ahead, told_ahead=True)
    seen = json.loads((tmp_path / "seen.json").read_text())
    assert seen["seen"] == list(range(20))  # every frame once, in order: none skipped
    assert seen["again"] == seen["seen"]  # asked again before its estimate: the same frame
    assert recorder.lockstep_timeouts == len(DROPPED)  # one wait each, then it moved on
    ahead = _sent_before_the_last_estimate(recorder)
    assert len(ahead) == 18 - len(DROPPED)
    if frames_ahead:
        assert sum(ahead) >= len(ahead) - 2, ahead  # the next frame was there as it answered
    else:
        assert not any(ahead), ahead
    estimated, truth, _ = recorder.paired()
    assert len(estimated) == 20 - len(DROPPED)  # the last frame too, after the one before it was dropped
    assert [e.xyz for e in estimated] == [t.xyz for t in truth]  # getGT() of the frame getImage() returned


def test_a_ros2_direct_node_is_still_held_frame_by_frame(kitti_bag: Path) -> None:
    recorder = _run(kitti_bag, EXERCISES / "ros2_direct_template.py", 1)
    assert len(recorder.estimates) == 20
    # it may pair the newest ground truth with the newest image: no frame goes out ahead
    ahead = _sent_before_the_last_estimate(recorder)
    assert len(ahead) == 18 and not any(ahead), ahead
