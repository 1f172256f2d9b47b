"""Read-only panels: source and student status, trajectory errors, the console.

Each panel keeps the text it last sent and sends again only when it changed, so a steady state
costs no traffic.
"""

from __future__ import annotations

import html
import threading
import time
from collections import deque
from typing import NamedTuple

import numpy as np
import viser

from ..runtime.controls import SourceStatus, StudentStatus, describe_student
from ..trajectory.metrics import Alignment
from ._trajectories import Pairs, PastRun

CONSOLE_LINES = 300
"""Lines of the student's output the console keeps."""
CONSOLE_LINE_CHARS = 2000
"""A longer line is cut there and ends with "…" (100 lines of 1 MB crashed the browser's tab)."""
CONSOLE_CHARS = 100_000
"""Most characters the console holds; the oldest lines go first."""
PLOT_POINTS = 1000
"""Most points sent per plot series; longer runs are thinned evenly."""
SKIPPED_WARN_FRACTION = 0.03
"""Past this share of skipped frames the page warns, prominently: the estimate is not comparable."""
SKIPPED_WARN_FRAMES = 3
"""...and only from this many on: one frame missed early in a run (the demo's reference at its
start-up, 1 of 27 frames) is not a slow student."""


class Rates(NamedTuple):
    """Each over a sliding window; None ("–" in the page) when there is nothing to measure."""

    source_hz: float | None
    """Input frames received per second; None while paused or after the end."""
    loop_hz: float | None
    """The student's loop rate (LOOP_RATE topic), None when not heard from lately."""
    estimate_hz: float | None
    """Estimates received per second, None before any."""


def _hz(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f} Hz"


def source_markdown(status: SourceStatus | None, rates: Rates, pass_number: int = 1) -> str:
    """Source line, frame line, rates; ``pass_number``: passes of frames seen (a looping source)."""
    if status is None:
        return "**Source** not available"
    if status.finished:
        state = "finished"
    elif status.waiting_for is not None:
        state = "waiting at frame 0"
    elif status.paused:
        state = "paused"
    else:
        state = "playing"
    total = f" of {status.frame_count}" if status.frame_count is not None else ""
    extras = [f"×{status.playback_rate:g}"]
    if status.lockstep:
        extras = ["lockstep"]
    if status.loop:
        extras.append(f"looping, pass {pass_number}")
    return (
        f"**Source** {status.name} · {state} ({', '.join(extras)})  \n"
        f"Frames sent {status.frame_index}{total}  \n"
        f"Source {_hz(rates.source_hz)} · Student loop {_hz(rates.loop_hz)} · "
        f"Estimates {_hz(rates.estimate_hz)}"
    )


def progress_percent(status: SourceStatus | None) -> float | None:
    """Progress through a bag or file, 0–100; None for live sources or when unknown."""
    if status is None or not status.frame_count:
        return None
    return float(np.clip(100.0 * status.frame_index / status.frame_count, 0.0, 100.0))


def student_markdown(status: StudentStatus | None) -> str:
    """The student line in words (``describe_student``: the same words as the terminal)."""
    if status is None or status.state == "none":
        return "**Student code** none (serve mode: publish on the topics yourself)"
    where = f" · `{status.path}`" if status.path else ""
    return f"**Student code** {describe_student(status)}{where}"


_BANNER = (
    '<div class="visual-odom-{kind}" style="margin:0.2em 0.5em;padding:0.45em 0.6em;border-radius:4px;'
    'font-size:0.85em;line-height:1.35;background:{background};color:{color};border-left:4px solid {edge}">'
    "{body}</div>"
)
_BANNER_COLOURS = {
    "error": ("#fde8e8", "#7a1010", "#d32f2f"),
    "warning": ("#fff4e0", "#6b4200", "#ef8f00"),
    "info": ("#e8f0fe", "#0d3c78", "#3b78e7"),
}


def banner_html(kind: str, body_html: str) -> str:
    """A coloured box (``error``, ``warning``, ``info``) around ``body_html`` (already escaped)."""
    background, color, edge = _BANNER_COLOURS[kind]
    return _BANNER.format(kind=kind, background=background, color=color, edge=edge, body=body_html)


def student_banner(status: StudentStatus | None) -> str:
    """What needs the student's attention about their process, highlighted; "" when nothing does."""
    if status is None or status.state in ("none", "finished"):
        return ""
    name = html.escape(status.path.rsplit("/", 1)[-1]) if status.path else "your code"
    words = html.escape(describe_student(status))
    fix = (
        "Fix the file and save: it runs again."
        if status.reloads_on_save
        else "Fix the file, then Run from start."
    )
    if status.state == "crashed":
        return banner_html("error", f"<b>{name} {words}</b><br>The traceback is in the Console. {fix}")
    if status.state == "could not start":
        return banner_html("error", f"<b>{name} {words}</b><br>{fix}")
    if status.state == "running" and status.no_estimate_s is not None:
        return banner_html(
            "warning",
            f"<b>{name} is {words}</b><br>Frames keep coming but no estimate is published: is the loop "
            "stuck, or waiting on something? See the Console.",
        )
    if status.state == "stopped":
        return banner_html("info", f"{name} {words}. <b>Run from start</b> (Controls) starts it again.")
    return ""


def source_banner(status: SourceStatus | None) -> str:
    """What the source waits for, or the frames the student skipped; "" when neither."""
    if status is None:
        return ""
    if status.waiting_for is not None:
        return banner_html(
            "info",
            f"<b>Waiting for {html.escape(status.waiting_for)}</b> before frame 0 goes out, so no frame is "
            "lost. Press <b>Play</b> (Controls) to start anyway.",
        )
    return skipped_banner(status)


def skipped_banner(status: SourceStatus) -> str:
    """Skipped frames: k of N (%), prominent with advice past ``SKIPPED_WARN_FRACTION``."""
    skipped, sent = status.frames_skipped, status.frame_index
    if skipped == 0 or sent == 0:
        return ""
    share = skipped / sent
    text = f"Your code skipped {skipped} of {sent} frames ({100 * share:.0f} %)"
    if share < SKIPPED_WARN_FRACTION or skipped < SKIPPED_WARN_FRAMES:
        return banner_html("info", f"{text}: it was busy when they came.")
    return banner_html(
        "warning",
        f"<b>{text}</b>: it is slower than the source, so it never saw them and its estimate is not "
        "comparable with <code>eval</code>. Turn on <b>Lockstep</b> (Controls) to hand over every frame.",
    )


class Errors(NamedTuple):
    """Position errors of the paired frames, metres."""

    frames: np.ndarray
    raw: np.ndarray
    """``|estimate - ground truth|`` per pair, as published."""
    aligned: np.ndarray | None
    """The same after the Sim(3) fit of the estimate to the ground truth; None if not fitted."""


def errors_of(pairs: Pairs, fit: Alignment | None) -> Errors:
    """Errors of ``pairs``, raw and (with a fit of the estimate onto the ground truth) aligned."""
    raw = np.linalg.norm(pairs.estimate - pairs.ground_truth, axis=1)
    aligned = None if fit is None else np.linalg.norm(fit.apply(pairs.estimate) - pairs.ground_truth, axis=1)
    return Errors(pairs.frames, raw, aligned)


def _rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2)))


def metrics_markdown(has_ground_truth: bool, ground_truth_points: int, errors: Errors) -> str:
    if not has_ground_truth and (ground_truth_points == 0 or len(errors.raw) == 0):
        # (poses still in flight from the previous source pair with nothing: not this source's)
        return "**Info** this source has no ground truth: no position errors"
    if len(errors.raw) == 0:
        return "**Info** no estimate paired with the ground truth yet"
    aligned = "–" if errors.aligned is None else f"{_rmse(errors.aligned):.3f} m"
    current_aligned = "" if errors.aligned is None else f" ({errors.aligned[-1]:.3f} m aligned)"
    return (
        f"**Position error** {errors.raw[-1]:.3f} m{current_aligned}  \n"
        f"**ATE RMSE** {_rmse(errors.raw):.3f} m · aligned {aligned} · {len(errors.raw)} frames"
    )


class StatusPanel:
    """Source line, progress bar, student line, and the banners that need attention."""

    def __init__(self, gui: viser.GuiApi) -> None:
        self._source_banner = gui.add_html("")
        self._student_banner = gui.add_html("")
        self._source = gui.add_markdown("**Source** waiting for the runtime")
        self._progress = gui.add_progress_bar(0.0, visible=False)
        self._student = gui.add_markdown(student_markdown(None))

    @property
    def banners_html(self) -> tuple[str, str]:
        """(source banner, student banner) as the page has them ("" when hidden)."""
        return self._source_banner.content, self._student_banner.content

    @property
    def texts(self) -> tuple[str, str]:
        """(source line, student line) as the page has them."""
        return self._source.content, self._student.content

    def update(
        self,
        source: SourceStatus | None,
        student: StudentStatus | None,
        rates: Rates,
        pass_number: int = 1,
    ) -> None:
        gone = student is not None and student.state in ("crashed", "could not start")
        waiting = source_banner(source) if not (gone and source and source.waiting_for) else ""
        for handle, content in (
            (self._source_banner, waiting),
            (self._student_banner, student_banner(student)),
        ):
            if handle.content != content:
                handle.content = content
        text = source_markdown(source, rates, max(pass_number, 1))
        if self._source.content != text:
            self._source.content = text
        percent = progress_percent(source)
        if percent is None:
            if self._progress.visible:
                self._progress.visible = False
        else:
            if abs(self._progress.value - percent) > 1e-6:
                # viser's props class declares ``value`` as a plain field, hiding the handle's setter.
                self._progress.value = percent  # type: ignore[misc]
            if not self._progress.visible:
                self._progress.visible = True
        text = student_markdown(student)
        if self._student.content != text:
            self._student.content = text


def past_run_of(run: int, positions: np.ndarray, errors: Errors) -> PastRun:
    """A finished run's estimate and its errors, for the list of previous runs."""
    if len(errors.raw) == 0:
        return PastRun(run, positions, None, None, len(positions))
    aligned = None if errors.aligned is None else _rmse(errors.aligned)
    return PastRun(run, positions, _rmse(errors.raw), aligned, len(errors.raw))


def past_runs_markdown(runs: list[PastRun]) -> str:
    """The previous runs' ATE, newest first; "" with none."""
    if not runs:
        return ""
    lines = ["**Previous runs** (faded in the scene)"]
    for past in reversed(runs):
        if past.ate_m is None:
            lines.append(f"run {past.run}: {past.frames} estimates, no ground truth")
            continue
        aligned = "–" if past.ate_aligned_m is None else f"{past.ate_aligned_m:.3f} m"
        lines.append(f"run {past.run}: ATE {past.ate_m:.3f} m · aligned {aligned} · {past.frames} frames")
    return "  \n".join(lines)


class MetricsPanel:
    """Current error, ATE RMSE and the previous runs' ATE (the plot over frames is the timeline's)."""

    def __init__(self, gui: viser.GuiApi) -> None:
        self._text = gui.add_markdown("**Info** waiting for ground truth")
        self._past = gui.add_markdown("")

    @property
    def past_runs_text(self) -> str:
        return self._past.content

    def show_past_runs(self, runs: list[PastRun]) -> None:
        text = past_runs_markdown(runs)
        if self._past.content != text:
            self._past.content = text

    def update(self, has_ground_truth: bool, ground_truth_points: int, errors: Errors) -> None:
        text = metrics_markdown(has_ground_truth, ground_truth_points, errors)
        if self._text.content != text:
            self._text.content = text


class ConsoleLine(NamedTuple):
    wall_time: float
    frame: int | None
    """The source's frame when the line came (None before the first)."""
    text: str
    separator: bool = False
    """A run start, drawn as a rule."""


_PREFIX_CHARS = len("00:00:00") + 6 + 1
"""The time and frame column of a console line (``_render_line``), in characters."""


class ConsolePanel:
    """The last lines the student's process printed, each with the time and the source frame,
    a rule at each run start; ``add_line`` and ``add_separator`` are safe from any thread."""

    def __init__(
        self,
        gui: viser.GuiApi,
        max_lines: int = CONSOLE_LINES,
        max_line_chars: int = CONSOLE_LINE_CHARS,
        max_chars: int = CONSOLE_CHARS,
    ) -> None:
        self._lines: deque[ConsoleLine] = deque(maxlen=max_lines)
        self._chars = 0
        self._max_line_chars = max_line_chars
        self._max_chars = max_chars
        self._lock = threading.Lock()
        self._dirty = True
        self._clear = gui.add_button("Clear console", icon=viser.Icon.ERASER, color="gray")
        self._clear.on_click(lambda _: self.clear())
        self._html = gui.add_html(self._render([]))

    def _append(self, line: ConsoleLine) -> None:
        """Holds the lock: keep ``line``, dropping the oldest past the character budget."""
        if len(self._lines) == self._lines.maxlen:
            self._chars -= len(self._lines[0].text)
        self._lines.append(line)
        self._chars += len(line.text)
        while self._chars > self._max_chars and len(self._lines) > 1:
            self._chars -= len(self._lines.popleft().text)
        self._dirty = True

    def add_line(self, line: str, frame: int | None = None) -> None:
        line = line.rstrip("\n")
        if len(line) > self._max_line_chars:
            line = line[: self._max_line_chars] + "…"
        with self._lock:
            self._append(ConsoleLine(time.time(), frame, line))

    def add_separator(self, text: str, frame: int | None = None) -> None:
        with self._lock:
            self._append(ConsoleLine(time.time(), frame, text, separator=True))

    def clear(self) -> None:
        with self._lock:
            self._lines.clear()
            self._chars = 0
            self._dirty = True

    def lines(self) -> list[str]:
        with self._lock:
            return [line.text for line in self._lines]

    @property
    def shown_html(self) -> str:
        """The console as the page has it (after the last flush)."""
        return self._html.content

    def flush(self) -> None:
        """Send the console if it changed since the last flush."""
        with self._lock:
            if not self._dirty:
                return
            lines, self._dirty = list(self._lines), False
        self._html.content = self._render(lines)

    @staticmethod
    def _render_line(line: ConsoleLine) -> str:
        clock = time.strftime("%H:%M:%S", time.localtime(line.wall_time))
        frame = "" if line.frame is None else f" f{line.frame}"
        text = html.escape(line.text)
        if line.separator:
            return (
                '<div style="border-top:1px solid #5a6b7a;margin:0.35em 0 0.15em;color:#8fb6d8;'
                f'white-space:pre-wrap">── {clock}{frame} · {text}</div>'
            )
        # A hanging indent: a wrapped line goes on under its text, never under the time column.
        return (
            f'<div style="white-space:pre-wrap;overflow-wrap:normal;word-break:normal;'
            f'padding-left:{_PREFIX_CHARS}ch;text-indent:-{_PREFIX_CHARS}ch">'
            f'<span style="color:#7d8590;user-select:none">{clock}{frame:>6} </span>{text}</div>'
        )

    @classmethod
    def _render(cls, lines: list[ConsoleLine]) -> str:
        if lines:
            body = "".join(cls._render_line(line) for line in lines)
        else:
            body = '<div style="color:#7d8590">(no output from the student code yet)</div>'
        # column-reverse keeps the box scrolled to its newest line without any script; long
        # tokens scroll sideways instead of breaking; the box's height can be dragged.
        return (
            '<div style="color:#7d8590;font-size:0.75em;margin:0 0.2em 0.25em">Each line: the time, '
            "then f<i>N</i>, the newest input frame when the line arrived; drag the box's corner to resize."
            "</div>"
            '<div class="visual-odom-console" style="display:flex;flex-direction:column-reverse;'
            "height:24em;min-height:6em;resize:vertical;overflow:auto;background:#111;color:#ddd;"
            'border-radius:4px;margin:0;padding:0.4em 0.5em">'
            '<div style="font-family:ui-monospace,monospace;font-size:0.72em;line-height:1.35">'
            f"{body}</div></div>"
        )
