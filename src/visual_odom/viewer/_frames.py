"""The timeline's memory: every input frame of the current run by number, with bounded JPEGs.

Frame *k* is the k-th input image of the run (0-based: the bag's frame k). A run starts over
when an input stamp goes back in time, as the trajectories do. The JPEGs of the input and the
student's debug image (matched by stamp) are kept for the last ``MAX_FRAMES`` frames and at
most ``MAX_BYTES`` in all; the stamp of every frame of the run is kept (8 bytes a frame), so a
frame's number is known for as long as the run lasts. An input frame that its source can read
again (a bag's) keeps, instead of a JPEG, the means to read it (``FrameAgain``, from its own
source: a switch to another source leaves it right).

Input frames join the run in the order they came (``add_frame``, on the thread that hands them
over), not when the images thread gets to their JPEG: a late JPEG of an earlier run's frame is
dropped instead of starting the run over.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Literal

from ..runtime.controls import FrameAgain

MAX_FRAMES = 2000
MAX_BYTES = 160 * 2**20
"""About 2,000 frames of both panels at 640 px wide, JPEG quality 75 (KITTI: ~35 kB each)."""

PanelName = Literal["input", "debug"]


class FrameStore:
    """Safe to use from any thread."""

    def __init__(self, max_frames: int = MAX_FRAMES, max_bytes: int = MAX_BYTES) -> None:
        self._lock = threading.Lock()
        self._max_frames = max_frames
        self._max_bytes = max_bytes
        self.generation = 0
        """Grows with every new run (the input stamps went back)."""
        self._stamps: list[int] = []
        self._index_of: dict[int, int] = {}
        self._jpegs: OrderedDict[tuple[PanelName, int], bytes] = OrderedDict()
        self._agains: dict[int, FrameAgain] = {}
        """By stamp: how to read again the input frames added without a JPEG."""
        self._bytes = 0

    def add_frame(self, stamp_ns: int, again: FrameAgain | None = None) -> int:
        """Input frame ``stamp_ns`` joins the run (a stamp before the last starts a new run);
        ``again`` reads it from its source instead of a JPEG. Its number."""
        with self._lock:
            if self._stamps and stamp_ns < self._stamps[-1]:
                self._clear()
            if stamp_ns not in self._index_of:
                self._index_of[stamp_ns] = len(self._stamps)
                self._stamps.append(stamp_ns)
            if again is not None:
                self._agains[stamp_ns] = again
            return self._index_of[stamp_ns]

    def add(self, panel: PanelName, stamp_ns: int, jpeg: bytes) -> int | None:
        """Keep a frame's JPEG (an input one only for a frame of this run); its number, if known."""
        with self._lock:
            if panel == "input" and stamp_ns not in self._index_of:
                return None
            key = (panel, stamp_ns)
            old = self._jpegs.pop(key, None)
            self._bytes += len(jpeg) - (len(old) if old is not None else 0)
            self._jpegs[key] = jpeg
            self._evict()
            return self._index_of.get(stamp_ns)

    def again(self, frame: int) -> FrameAgain | None:
        """How to read input frame ``frame`` from its source, when it was added without a JPEG."""
        with self._lock:
            if not 0 <= frame < len(self._stamps):
                return None
            return self._agains.get(self._stamps[frame])

    def _evict(self) -> None:
        oldest_kept = self._stamps[-self._max_frames] if len(self._stamps) > self._max_frames else None
        while self._jpegs and (
            self._bytes > self._max_bytes
            or (oldest_kept is not None and next(iter(self._jpegs))[1] < oldest_kept)
        ):
            _, jpeg = self._jpegs.popitem(last=False)
            self._bytes -= len(jpeg)

    def _clear(self) -> None:
        self.generation += 1
        self._stamps.clear()
        self._index_of.clear()
        self._jpegs.clear()
        self._agains.clear()
        self._bytes = 0

    def reset(self) -> None:
        with self._lock:
            self._clear()

    def count(self) -> int:
        """Input frames seen in this run."""
        with self._lock:
            return len(self._stamps)

    def newest(self) -> int | None:
        with self._lock:
            return len(self._stamps) - 1 if self._stamps else None

    def stamp(self, frame: int) -> int | None:
        with self._lock:
            return self._stamps[frame] if 0 <= frame < len(self._stamps) else None

    def frame_of(self, stamp_ns: int) -> int | None:
        with self._lock:
            return self._index_of.get(stamp_ns)

    def jpeg(self, panel: PanelName, frame: int) -> bytes | None:
        """The frame's JPEG for ``panel``; None if it never came or is no longer kept."""
        with self._lock:
            if not 0 <= frame < len(self._stamps):
                return None
            return self._jpegs.get((panel, self._stamps[frame]))

    def kept_bytes(self) -> int:
        with self._lock:
            return self._bytes
