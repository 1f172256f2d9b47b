"""Walks a source in time order on its own thread: pacing, pause, rate, loop, restart, lockstep."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from functools import partial

from ..errors import VisualOdomError
from ..sources import FrameSource, SourceItem
from ..types import Frame

log = logging.getLogger(__name__)


def check_rate(rate: float) -> None:
    if not (rate > 0 and math.isfinite(rate)):
        raise VisualOdomError(f"the playback rate must be positive, got {rate}; try --rate 1")


class GateClosed(VisualOdomError):
    """Raised by a gate to end the pass for good; whoever gave the gate reports it."""


class Playback:
    """Emits a source's items at recorded speed × rate, or, in lockstep, one frame per estimate."""

    def __init__(
        self,
        source: FrameSource,
        emit: Callable[[SourceItem], None],
        *,
        rate: float = 1.0,
        loop: bool = False,
        gate: Callable[[Frame], None] | None = None,
        lockstep: bool | None = None,
        held: bool = False,
        on_pass_start: Callable[[FrameSource, Frame], None] | None = None,
        before_pass: Callable[[int], None] | None = None,
        prepare: Callable[[SourceItem], None] | None = None,
    ) -> None:
        """``prepare``: called with each item as it is read, before the lockstep gate holds it,
        so work done there (encoding a frame) overlaps the student's work on the last frame."""
        check_rate(rate)
        self.source = source
        self._emit = emit
        self._prepare = prepare
        self._gate = gate
        self.lockstep = gate is not None and lockstep is not False
        """Whether ``gate`` holds each frame's successor (switchable; by default when a gate is given)."""
        self._on_pass_start = on_pass_start
        self._before_pass = before_pass  # before the first pass and each a loop starts (not a restart's)
        self.passes = 0
        """Passes started (the first is 1): each restart and each loop starts one."""
        self._step_credit = 0
        self.frames_ahead = 0
        """In lockstep, how many frames may go out beyond the oldest one still unanswered: 0 holds
        each frame until the last one's estimate; 1 sends the next while the student works on
        the last (a batch run with a HAL student, which takes frames in order: see the runtime)."""
        self.rate = rate
        self.loop = loop
        self.paused = False
        self.held = held
        """Nothing goes out, not even what comes before the next frame: the runtime waits for
        someone to listen before a pass starts (``release`` ends it)."""
        self.finished = threading.Event()
        self.error: VisualOdomError | None = None
        """Why the last pass ended early (a bag that cannot be read on, say); ``finished`` is set."""
        self.frames_emitted = 0
        self._measured_rate_hz = 0.0
        self._last_frame_time: float | None = None
        self._wake = threading.Condition()
        self._generation = 0  # bumped by restart/switch/stop: the walk starts over or ends
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name="playback", daemon=True)

    def start(self) -> None:
        self._thread.start()

    # --- controls (any thread)
    def _change(self, **changes: object) -> None:
        with self._wake:
            for name, value in changes.items():
                setattr(self, name, value)
            self._wake.notify_all()

    def pause(self) -> None:
        self._change(paused=True)

    def resume(self) -> None:
        self._change(paused=False, _step_credit=0)

    def step(self) -> None:
        """While paused, let exactly one more frame out (in lockstep, once the last one's estimate
        came); what follows it in the source up to the next frame (its ground truth) goes with it."""
        with self._wake:
            if self.paused:
                self._step_credit += 1
                self._wake.notify_all()

    def set_rate(self, rate: float) -> None:
        check_rate(rate)
        self._change(rate=rate)

    def set_loop(self, loop: bool) -> None:
        self._change(loop=loop)

    def set_lockstep(self, on: bool) -> None:
        self._change(lockstep=on and self._gate is not None)

    def hold(self) -> None:
        self._change(held=True)

    def release(self) -> None:
        self._change(held=False)

    def restart(self, source: FrameSource | None = None, *, held: bool | None = None) -> None:
        """Start over from the beginning, of ``source`` if one is given; ``held``: the new pass
        holds its first item until ``release``."""
        with self._wake:
            if source is not None:
                self.source = source
            if held is not None:
                self.held = held
            self._generation += 1
            self._step_credit = 0
            self.finished.clear()
            self._wake.notify_all()

    def stop(self, join: bool = True) -> None:
        """End the walk; ``join=False`` returns at once (close a blocking source, then ``stop()``)."""
        with self._wake:
            self._stopped = True
            self._generation += 1
            self._wake.notify_all()
        if join and self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=10)

    @property
    def generation(self) -> int:
        """Changes whenever the current pass is abandoned (restart, switch, stop)."""
        return self._generation

    @property
    def running(self) -> bool:
        """The walk's thread is alive (it ends only with ``stop``)."""
        return self._thread.is_alive()

    @property
    def rate_hz(self) -> float:
        return self._measured_rate_hz

    # --- the walk
    def _run(self) -> None:
        looped = True  # the first pass, and each pass a loop (not a restart) starts
        while not self._stopped:
            with self._wake:
                generation, source = self._generation, self.source
                self.error = None
            self.frames_emitted = 0
            self._last_frame_time = None
            self.passes += 1
            if self._before_pass is not None and looped:
                self._before_pass(self.passes)
            try:
                completed = self._walk(source, generation)
            except VisualOdomError as err:
                if self._stopped:  # the source was closed under us: that is the stop
                    return
                if not isinstance(err, GateClosed):
                    log.error("%s: %s", source.name, err)
                self.error, completed = err, True
            with self._wake:
                if self._stopped:
                    return
                looped = completed and self._generation == generation
                if completed and (not self.loop or self.error is not None):
                    self.finished.set()
                    # wait for a restart (or a change to loop) instead of ending the thread
                    self._wake.wait_for(partial(self._may_go_on, generation))
                    if self._generation == generation and self.loop:
                        self.finished.clear()

    def _may_go_on(self, generation: int) -> bool:
        """After the end of a pass: restarted, looping again, or stopped."""
        return self._generation != generation or (self.loop and self.error is None) or self._stopped

    def _walk(self, source: FrameSource, generation: int) -> bool:
        """One pass; True when the source ran out, False when interrupted.

        In lockstep the gate holds a frame's successor (``frames_ahead`` frames later, the one
        after those), not the items after it, so ground truth recorded beside a frame goes out
        with it. The pass ends once each frame still unanswered has been waited for."""
        pace = _Pace()
        unanswered: deque[Frame] = deque()  # sent and not yet waited for, oldest first
        for item in self._announced(source.items(), source):
            if self._prepare is not None:
                self._prepare(item)
            if item.frame is not None and self._gate is not None and self.lockstep:
                while len(unanswered) > self.frames_ahead:
                    self._gate(unanswered.popleft())
            if not self._wait_until_due(item, generation, pace):
                return False
            self._emit(item)
            if item.frame is not None:
                self._count_frame()
                if not (self._gate is not None and self.lockstep):
                    unanswered.clear()  # the last frame only: turning lockstep on holds its successor
                unanswered.append(item.frame)
        while unanswered and self._gate is not None and self.lockstep:
            self._gate(unanswered.popleft())
        return True

    def _announced(self, items: Iterator[SourceItem], source: FrameSource) -> Iterator[SourceItem]:
        """``items``, read ahead to the pass's first frame, which ``on_pass_start`` sees before any
        item goes out (so the runtime can announce the camera before anyone sees a frame)."""
        ahead: list[SourceItem] = []
        for item in items:
            ahead.append(item)
            if item.frame is not None:
                if self._on_pass_start is not None:
                    self._on_pass_start(source, item.frame)
                break
        yield from ahead
        yield from items

    def _wait_until_due(self, item: SourceItem, generation: int, pace: _Pace) -> bool:
        """Block while held, paused or until the item's time has come; False if interrupted."""
        paced = item.offset_s is not None and not self.lockstep
        with self._wake:
            while True:
                if self._generation != generation:
                    return False
                if self.held:
                    self._wake.wait()
                    pace.anchor = None
                    continue
                if self.paused:
                    # Pause holds the next frame: what came with the last one (its ground truth)
                    # still goes out, and a step lets one frame through.
                    if item.frame is None:
                        return True
                    if self._step_credit > 0:
                        self._step_credit -= 1
                        pace.anchor = None
                        return True
                    self._wake.wait()
                    pace.anchor = None
                    continue
                if not paced:
                    return True
                assert item.offset_s is not None  # paced items have one
                if pace.anchor is None or pace.rate != self.rate:
                    pace.anchor, pace.rate = (time.monotonic(), item.offset_s), self.rate
                wall, offset = pace.anchor
                remaining = wall + (item.offset_s - offset) / pace.rate - time.monotonic()
                if remaining <= 0:
                    return True
                self._wake.wait(timeout=remaining)

    def _count_frame(self) -> None:
        self.frames_emitted += 1
        now = time.monotonic()
        if self._last_frame_time is not None:
            instant = 1.0 / max(now - self._last_frame_time, 1e-6)
            self._measured_rate_hz = (
                instant if self._measured_rate_hz == 0 else 0.8 * self._measured_rate_hz + 0.2 * instant
            )
        self._last_frame_time = now


class _Pace:
    """Wall time and source offset that the current pace counts from, and its rate."""

    def __init__(self) -> None:
        self.anchor: tuple[float, float] | None = None
        self.rate = 1.0
