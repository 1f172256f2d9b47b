"""What the runtime takes from the bus and the student is bounded: output lines, foreign stamps."""

from __future__ import annotations

import io

from visual_odom.runtime.recorder import Recorder
from visual_odom.runtime.student import bounded_lines
from visual_odom.types import StampedPose


def test_student_output_lines_are_cut_and_a_line_without_newline_is_not_held_whole() -> None:
    stream = io.StringIO("short\n" + "y" * 10_000 + "\n" + "z" * 5000 + "\nend without newline")
    lines = list(bounded_lines(stream, limit=2000))
    assert lines == ["short", "y" * 2000 + "…", "z" * 2000 + "…", "end without newline"]
    exact = list(bounded_lines(io.StringIO("a" * 2000 + "\n" + "b" * 2001 + "\nc"), limit=2000))
    assert exact == ["a" * 2000, "b" * 2000 + "…", "c"]


def test_the_recorder_takes_estimates_only_for_frames_of_this_pass() -> None:
    recorder = Recorder(ros_domain_id=7)
    recorder.add_frame(100)
    assert recorder.add_estimate(StampedPose(100, (1.0, 0.0, 0.0)))
    assert not recorder.add_estimate(StampedPose(200, (2.0, 0.0, 0.0)))  # another runtime's frame
    recorder.reset()  # the source restarted
    assert not recorder.add_estimate(StampedPose(100, (1.0, 0.0, 0.0)))
    summary = recorder.summary()
    assert summary["frames_with_estimate"] == 0 and summary["estimates_refused"] == 1
    assert summary["ros_domain_id"] == 7
