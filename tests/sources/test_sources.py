"""Video and bag sources: what they yield, in what order and at what offsets; playback pacing."""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from visual_odom.bus import topics
from visual_odom.errors import BagError, VideoError
from visual_odom.runtime.playback import Playback
from visual_odom.sources import SourceItem, open_source
from visual_odom.types import Frame


def test_video_frames_at_native_size_and_file_rate(video_file: Path) -> None:
    source = open_source(video=video_file)
    frames = [item.frame for item in source.items()]
    assert source.frame_count == 40 and len(frames) == 40 and source.has_ground_truth is False
    assert all(f is not None and f.image.shape == (376, 1240, 3) for f in frames)  # never rescaled
    assert [f.number for f in frames] == list(range(40))  # type: ignore[union-attr]
    assert frames[10].stamp_ns == 1_000_000_000  # type: ignore[union-attr]  # 10 fps
    assert len(list(source.items())) == 40  # a second pass starts over


def test_video_fps_override(video_file: Path) -> None:
    items = list(open_source(video=video_file, fps=20).items())
    assert items[10].offset_s == pytest.approx(0.5)


def test_zero_frame_and_non_video_files_are_clear_errors(tmp_path: Path) -> None:
    (tmp_path / "empty.mp4").write_bytes(b"")
    (tmp_path / "text.avi").write_text("not a video")
    for name in ("empty.mp4", "text.avi", "missing.mkv"):
        with pytest.raises(VideoError, match=name):
            open_source(video=tmp_path / name)


def test_bag_source_pairs_frames_with_ground_truth(kitti_bag: Path, kitti_dir: Path) -> None:
    source = open_source(bag=kitti_bag)
    items = list(source.items())
    frames = [i.frame for i in items if i.frame is not None]
    truth = [i.ground_truth for i in items if i.ground_truth is not None]
    assert len(frames) == 20 == len(truth) and source.frame_count == 20 and source.has_ground_truth
    assert {f.stamp_ns for f in frames} == {t.stamp_ns for t in truth}
    first_png = cv2.imread(str(kitti_dir / "image_0" / "000000.png"))
    np.testing.assert_array_equal(frames[0].image, first_png)
    assert {i.passthrough[0] for i in items if i.passthrough} >= {
        topics.KITTI_IMAGE.name,
        topics.GT_POSE.name,
    }
    offsets = [i.offset_s for i in items]
    assert offsets == sorted(offsets) and offsets[0] == 0.0
    assert source.intrinsics is not None and source.intrinsics.fx == pytest.approx(718.856)


def test_a_bag_reads_a_frame_of_a_pass_again_and_a_video_does_not(kitti_bag: Path, video_file: Path) -> None:
    """The viewer's timeline keeps no copy of a bag's frames: it has the bag read frame k again,
    on its own thread, while a pass goes on."""
    source = open_source(bag=kitti_bag, start_s=1.0)
    assert source.reads_frames_again
    items = source.items()
    frames = [item.frame for item in itertools.islice(items, 12) if item.frame is not None]
    assert source.frame_again(len(frames)) is None  # no pass has reached it yet
    reads: list[Frame | None] = []
    wanted = (0, len(frames) - 1)
    reader = threading.Thread(target=lambda: reads.extend(source.frame_again(k) for k in wanted))
    reader.start()
    reader.join()
    for again, frame in zip(reads, (frames[0], frames[-1]), strict=True):
        assert again is not None and again.number == frame.number and again.stamp_ns == frame.stamp_ns
        np.testing.assert_array_equal(again.image, frame.image)
    rest = [item.frame for item in items if item.frame is not None]  # the pass went on unharmed
    assert rest and rest[0].number == frames[-1].number + 1
    video = open_source(video=video_file)
    next(video.items())
    assert not video.reads_frames_again and video.frame_again(0) is None


def test_bag_start_offset_skips_the_beginning(kitti_bag: Path) -> None:
    frames = [i.frame for i in open_source(bag=kitti_bag, start_s=1.0).items() if i.frame]
    assert 8 <= len(frames) <= 11 and frames[0].number == 0


def test_exactly_one_input(video_file: Path, kitti_bag: Path) -> None:
    with pytest.raises(Exception, match="exactly one input"):
        open_source(bag=kitti_bag, video=video_file)
    with pytest.raises(BagError):
        open_source(bag=video_file)


class _Timeline:
    """A source of 10 frames at 10 Hz, made of real video frames."""

    kind, name, frame_count, intrinsics, has_ground_truth, passthrough_topics = (
        "video",
        "t",
        10,
        None,
        False,
        [],
    )

    def __init__(self, video_file: Path) -> None:
        self.items_list = [i for i, _ in zip(open_source(video=video_file).items(), range(10), strict=False)]

    def items(self):  # type: ignore[no-untyped-def]
        yield from self.items_list

    def close(self) -> None:
        pass


def _record(playback_kwargs: dict, video_file: Path) -> tuple[Playback, list[tuple[float, SourceItem]]]:
    emitted: list[tuple[float, SourceItem]] = []
    playback = Playback(
        _Timeline(video_file), lambda item: emitted.append((time.monotonic(), item)), **playback_kwargs
    )
    return playback, emitted


def test_playback_paces_at_recorded_speed_times_rate(video_file: Path) -> None:
    playback, emitted = _record({"rate": 2.0}, video_file)
    playback.start()
    assert playback.finished.wait(timeout=10)
    spans = emitted[-1][0] - emitted[0][0]
    assert 0.40 <= spans <= 0.7  # 9 intervals of 0.1 s at rate 2
    assert playback.frames_emitted == 10
    playback.stop()


def test_pause_holds_frames_and_restart_starts_over(video_file: Path) -> None:
    playback, emitted = _record({"rate": 1.0}, video_file)
    playback.pause()
    playback.start()
    assert not playback.finished.wait(timeout=0.3) and emitted == []
    playback.resume()
    playback.set_rate(50.0)
    assert playback.finished.wait(timeout=10)
    assert [item.frame.number for _, item in emitted] == list(range(10))  # type: ignore[union-attr]
    playback.restart()
    assert playback.finished.wait(timeout=10) and len(emitted) == 20
    playback.stop()


def test_lockstep_gate_holds_each_frame(video_file: Path) -> None:
    arrived = threading.Condition()
    released = threading.Semaphore(0)
    gated: list[int] = []

    def gate(frame) -> None:  # type: ignore[no-untyped-def]
        with arrived:
            gated.append(frame.number)
            arrived.notify_all()
        released.acquire()

    playback, emitted = _record({"gate": gate}, video_file)
    playback.start()
    for expected in range(10):
        with arrived:
            assert arrived.wait_for(lambda: len(gated) > expected, timeout=5)
        assert len(emitted) == expected + 1  # nothing runs ahead of the gate
        released.release()
    assert playback.finished.wait(timeout=5) and gated == list(range(10))
    playback.stop()


def test_loop_starts_over_until_turned_off(video_file: Path) -> None:
    playback, emitted = _record({"rate": 100.0, "loop": True}, video_file)
    playback.start()
    assert not playback.finished.wait(timeout=0.5)
    assert len(emitted) > 10  # went round at least once
    playback.set_loop(False)
    assert playback.finished.wait(timeout=10) and len(emitted) % 10 == 0
    playback.stop()


def test_bag_max_frames_ends_after_those_frames_and_their_ground_truth(kitti_bag: Path) -> None:
    source = open_source(bag=kitti_bag, max_frames=5)
    items = list(source.items())
    frames = [i.frame for i in items if i.frame]
    truth = [i.ground_truth for i in items if i.ground_truth]
    assert source.frame_count == 5 and len(frames) == 5
    assert [t.stamp_ns for t in truth] == [f.stamp_ns for f in frames]


def test_bag_truth_of_frame_k_goes_out_after_frame_k_minus_1_and_before_frame_k(kitti_bag: Path) -> None:
    """So a node that looks the truth up when frame k arrives finds it, whatever the executor
    does with two topics arriving together (the KITTI bag records the pose after the image)."""
    items = list(open_source(bag=kitti_bag).items())
    order = [
        ("frame", i.frame.stamp_ns) if i.frame else ("truth", i.ground_truth.stamp_ns)
        for i in items
        if i.frame or i.ground_truth
    ]  # type: ignore[union-attr]
    frames = [stamp for kind, stamp in order if kind == "frame"]
    assert order[:2] == [("truth", frames[0]), ("frame", frames[0])]
    for k in range(1, len(frames)):
        position = order.index(("frame", frames[k - 1]))
        assert order[position + 1] == ("truth", frames[k])  # right after frame k-1
    assert order[-1] == ("frame", frames[-1])  # no truth without its frame
    truth_items = [i for i in items if i.ground_truth is not None]
    assert all(i.passthrough is not None and i.passthrough[0] == topics.GT_POSE.name for i in truth_items)
    offsets = [i.offset_s for i in items]
    assert offsets == sorted(offsets)  # nothing goes out later than recorded


def test_a_bag_cut_short_sends_no_truth_past_its_last_frame(kitti_bag: Path) -> None:
    items = list(open_source(bag=kitti_bag, max_frames=5).items())
    frames = [i.frame.stamp_ns for i in items if i.frame is not None]
    truth = [i.ground_truth.stamp_ns for i in items if i.ground_truth is not None]
    assert len(frames) == 5 and truth == frames
