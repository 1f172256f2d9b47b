"""Playback over a real bag, no ROS: pause holds frames, a step lets exactly one through, and
every pass (each loop) is announced before it starts."""

from __future__ import annotations

import gc
import threading
import weakref
from pathlib import Path

import numpy as np

from visual_odom.runtime.playback import Playback
from visual_odom.sources import SourceItem, open_source
from visual_odom.types import Frame


class Emitted:
    """What the playback emitted, in order: ``("frame", k)``, ``("truth", stamp)``, ``("other", topic)``."""

    def __init__(self) -> None:
        self.items: list[tuple[str, object]] = []
        self.changed = threading.Condition()

    def __call__(self, item: SourceItem) -> None:
        with self.changed:
            if item.frame is not None:
                self.items.append(("frame", item.frame.number))
            elif item.ground_truth is not None:
                self.items.append(("truth", item.ground_truth.stamp_ns))
            else:
                self.items.append(("other", item.passthrough[0] if item.passthrough else None))
            self.changed.notify_all()

    def frames(self) -> list[int]:
        with self.changed:
            return [int(value) for kind, value in self.items if kind == "frame"]  # type: ignore[call-overload]

    def wait_for(self, predicate, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
        with self.changed:
            assert self.changed.wait_for(lambda: predicate(list(self.items)), timeout), self.items


def held_after(frame: int):  # type: ignore[no-untyped-def]
    """The items after ``frame`` up to the next frame have gone out: the walk waits at that frame."""

    def done(items: list[tuple[str, object]]) -> bool:
        if ("frame", frame) not in items:
            return False
        after = items[items.index(("frame", frame)) + 1 :]
        return any(kind == "truth" for kind, _ in after) and any(kind == "other" for kind, _ in after)

    return done


def test_pause_holds_frames_and_a_step_publishes_exactly_one_with_its_ground_truth(kitti_bag: Path) -> None:
    emitted = Emitted()
    playback = Playback(open_source(bag=kitti_bag), emitted, rate=50.0)
    playback.pause()
    playback.start()
    try:
        emitted.wait_for(lambda items: len(items) >= 1)  # the camera info before frame 0 goes out
        assert emitted.frames() == []
        for k in range(3):
            playback.step()
            emitted.wait_for(held_after(k))
            assert emitted.frames() == list(range(k + 1))
        playback.resume()
        assert playback.finished.wait(timeout=30)
        assert emitted.frames() == list(range(20))
    finally:
        playback.stop()


def test_a_step_while_playing_is_ignored_and_each_loop_is_a_new_pass(kitti_bag: Path) -> None:
    emitted = Emitted()
    passes: list[int] = []
    playback = Playback(open_source(bag=kitti_bag), emitted, rate=100.0, loop=True, before_pass=passes.append)
    playback.step()  # not paused: nothing to do
    playback.start()
    try:
        emitted.wait_for(lambda items: sum(kind == "frame" for kind, _ in items) >= 45)
        assert passes[:3] == [1, 2, 3] and playback.passes >= 3
        frames = emitted.frames()
        assert frames[:40] == list(range(20)) * 2  # every pass starts at frame 0
    finally:
        playback.stop()


def test_in_lockstep_frames_ahead_lets_that_many_more_frames_out_before_the_gate(kitti_bag: Path) -> None:
    emitted = Emitted()
    gated: list[int] = []
    answered = threading.Semaphore(0)

    def gate(frame: Frame) -> None:  # the estimate of ``frame`` comes when the test says
        with emitted.changed:
            gated.append(frame.number)
            emitted.changed.notify_all()
        assert answered.acquire(timeout=20)

    playback = Playback(open_source(bag=kitti_bag), emitted, gate=gate, lockstep=True)
    playback.frames_ahead = 1
    playback.start()
    try:
        emitted.wait_for(lambda items: ("frame", 1) in items)
        emitted.wait_for(lambda items: gated == [0])  # frame 1 went out with frame 0 unanswered...
        assert emitted.frames() == [0, 1]  # ...and frame 2 waits for frame 0's estimate
        answered.release()
        emitted.wait_for(lambda items: ("frame", 2) in items and gated == [0, 1])
        assert emitted.frames() == [0, 1, 2]
        for _ in range(19):
            answered.release()
        assert playback.finished.wait(timeout=30)
        assert emitted.frames() == list(range(20)) and gated == list(range(20))  # the last two at the end
    finally:
        for _ in range(3):
            answered.release()
        playback.stop()


def test_out_of_lockstep_the_walk_keeps_no_frame_but_the_last(kitti_bag: Path) -> None:
    images: list[weakref.ref[np.ndarray]] = []
    alive: list[int] = []  # at each frame, the frames' images not yet freed

    def emit(item: SourceItem) -> None:
        if item.frame is not None:
            images.append(weakref.ref(item.frame.image))
            gc.collect()
            alive.append(sum(image() is not None for image in images))

    playback = Playback(open_source(bag=kitti_bag), emit, rate=100.0, gate=lambda frame: None, lockstep=False)
    playback.start()
    try:
        assert playback.finished.wait(timeout=30)
        # this frame, the last one, and the pass's first (read ahead to announce the camera)
        assert len(alive) == 20 and max(alive) <= 3, alive
    finally:
        playback.stop()
