"""Hints that point at the cause: one line each, with the frame, from what the viewer already sees.

Pure functions of the run so far (estimated positions by frame, rates, times); the viewer
shows their lines under the timeline and marks the jumps on it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

JUMP_FACTOR = 5.0
"""A step of the estimate this many times the run's median step is a jump."""
MIN_JUMP_M = 0.5
"""Steps shorter than this are never jumps (a standing car's jitter has a tiny median)."""
MIN_STEPS = 5
"""Steps needed before the median means anything."""
SILENCE_S = 3.0
"""No estimate for this long while frames come is worth a line."""
SLOW_LOOP_FACTOR = 0.5
"""A student loop under this fraction of the source rate cannot take every frame."""
SHOWN_JUMPS = 5
"""Jumps listed (the largest); all are marked on the plot."""


class Jump(NamedTuple):
    frame: int
    step_m: float
    median_m: float


def jumps(frames: np.ndarray, positions: np.ndarray, factor: float = JUMP_FACTOR) -> list[Jump]:
    """Frames where the estimate moved at least ``factor`` × the median step (and ``MIN_JUMP_M``)
    since the previous estimate; ``frames`` (N,) ascending, ``positions`` (N, 3)."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(positions) <= MIN_STEPS:
        return []
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    finite = steps[np.isfinite(steps)]
    if len(finite) == 0:
        return []
    median = float(np.median(finite))
    threshold = max(factor * median, MIN_JUMP_M)
    return [Jump(int(frames[i + 1]), float(steps[i]), median) for i in np.flatnonzero(steps >= threshold)]


def jump_line(jump: Jump) -> str:
    ratio = (
        ""
        if jump.median_m <= 0
        else f", {jump.step_m / jump.median_m:.0f}× the median step {jump.median_m:.2f} m"
    )
    return (
        f"Frame {jump.frame}: the estimate jumped {jump.step_m:.1f} m{ratio}. "
        "Step to it on the timeline and look at the debug image."
    )


def silence_line(newest_frame: int, last_estimate_frame: int | None, silent_s: float, running: bool) -> str:
    since = (
        "no estimate yet" if last_estimate_frame is None else f"no estimate since frame {last_estimate_frame}"
    )
    why = (
        "does the loop call showEstimatedPoint for each new frame?"
        if running
        else "the student code has stopped (see the Console)."
    )
    return f"Frame {newest_frame}: {since} ({silent_s:.0f} s): {why}"


def slow_loop_line(newest_frame: int, loop_hz: float, source_hz: float) -> str:
    return (
        f"Frame {newest_frame}: the student loop runs at {loop_hz:.1f} Hz while frames come at "
        f"{source_hz:.1f} Hz, so frames are skipped: try Lockstep, a lower Rate, or a faster loop."
    )


def skipped_line(newest_frame: int, skipped: int) -> str:
    return (
        f"Frame {newest_frame}: the student code skipped {skipped} frames: "
        "use Lockstep to get every frame, or lower the Rate."
    )


def is_silent(playing: bool, frames_since_estimate: int, silent_s: float) -> bool:
    """Frames keep coming and no estimate has for ``SILENCE_S``."""
    return playing and frames_since_estimate >= 2 and silent_s >= SILENCE_S


def is_slow_loop(loop_hz: float | None, source_hz: float | None) -> bool:
    return (
        loop_hz is not None
        and source_hz is not None
        and source_hz > 0
        and loop_hz < SLOW_LOOP_FACTOR * source_hz
    )
