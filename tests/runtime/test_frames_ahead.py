"""Lockstep with a frame sent ahead (``eval``, ``grade``): a HAL student gets the next frame while
it works on the last, and sees exactly what lockstep without it shows; a ROS 2-direct node is
still held frame by frame. Real rclpy, a real bag, real student processes."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from visual_odom.bundled import EXERCISES
from visual_odom.runtime.recorder import Recorder
from visual_odom.runtime.runtime import Runtime
from visual_odom.sources import open_source

pytestmark = pytest.mark.slow

# Takes 30 ms a frame, asks for each frame twice, and answers none for frame 3 (as a solution
# that drops a frame it cannot track): lockstep without frames ahead would show it frame 3 until
# the runtime goes on without its estimate, and each frame once, in order.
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
    time.sleep(0.03)
    if seen[-1] != 3:
        WebGUI.showEstimatedPoint(WebGUI.getGT())
    json.dump({"seen": seen, "again": again}, open("seen.json", "w"))
"""


def _run(bag: Path, student: Path) -> Recorder:
    runtime = Runtime(
        open_source(bag=bag), lockstep=True, student_path=student, lockstep_timeout_s=1.0, frames_ahead=1
    )
    try:
        runtime.start()
        assert runtime.playback.finished.wait(timeout=60)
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


def test_a_hal_student_gets_the_next_frame_while_it_works_and_sees_what_lockstep_shows(
    kitti_bag: Path, tmp_path: Path
) -> None:
    student = tmp_path / "exercise.py"
    student.write_text(HAL_SEEING_FRAMES)
    recorder = _run(kitti_bag, student)
    seen = json.loads((tmp_path / "seen.json").read_text())
    assert seen["seen"] == list(range(20))  # every frame once, in order: none skipped
    assert seen["again"] == seen["seen"]  # asked again before its estimate: the same frame
    assert recorder.lockstep_timeouts == 1  # frame 3, which it never answered
    ahead = _sent_before_the_last_estimate(recorder)
    assert len(ahead) == 17 and sum(ahead) >= 14, ahead  # the next frame was there as it answered
    estimated, truth, _ = recorder.paired()
    assert len(estimated) == 19  # getGT() of the frame getImage() returned, though the next had come
    assert [e.xyz for e in estimated] == [t.xyz for t in truth]


def test_a_ros2_direct_node_is_still_held_frame_by_frame(kitti_bag: Path) -> None:
    recorder = _run(kitti_bag, EXERCISES / "ros2_direct_template.py")
    assert len(recorder.estimates) == 20
    # it may pair the newest ground truth with the newest image: no frame goes out ahead
    ahead = _sent_before_the_last_estimate(recorder)
    assert len(ahead) == 18 and not any(ahead), ahead
