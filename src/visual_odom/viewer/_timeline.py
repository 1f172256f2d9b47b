"""The timeline: the error plot over frames, a frame slider under it on the same x range, step
buttons and the hints.

Moving the slider (or ◀ / ▶, or the ←/→ or P / N keys) pauses the source and shows frame k: the
viewer puts frame k's stored images in the panels and marks its poses in the scene. ▶ at the
newest frame of a paused source asks the runtime for exactly one more frame (in lockstep, once
the student has estimated the last one). Play goes back to live. The state is shared: every tab
sees the same frame.

Viser 1.1 sends no click events from a plot, so the slider, drawn right under the plot with the
same x range, is where a click picks a frame; the jumps are marked on the plot (yellow dots)
and named, with their frame, in the hints.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import viser
import viser.uplot

from ._hints import Jump

PLOT_POINTS = 1000
"""Most points sent per plot series; longer runs are thinned evenly."""
_PREVIOUS, _PAUSE, _PLAY, _NEXT = "◀", "Pause", "Play", "▶"
_StepKey = Literal["arrowleft", "arrowright", "P", "N"]
"""The timeline's step keys (among viser's hotkey names)."""


def _step_on_trigger(on_step: Callable[[int], None], step: int, _event: object) -> None:
    on_step(step)


class Timeline:
    """Widgets of the timeline; ``on_pick(k)``, ``on_step(+1 | -1)``, ``on_play()``, ``on_pause()``."""

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        on_pick: Callable[[int], None],
        on_step: Callable[[int], None],
        on_play: Callable[[], None],
        on_pause: Callable[[], None],
    ) -> None:
        gui = server.gui
        self._on_pick = on_pick
        empty = np.zeros(0)
        self._plot = gui.add_uplot(
            (empty, empty, empty, empty, empty),
            self._series(aligned=False),
            title="Position error per frame",
            scales=self._scales(1, 1.0),
            legend=viser.uplot.Legend(show=True, live=False),
            cursor=viser.uplot.Cursor(show=True, drag=viser.uplot.Cursor_Drag(x=False, y=False)),
            aspect=2.6,
            visible=False,
        )
        self._aligned_shown = False
        self._plotted: tuple[int, int, bool, int | None] | None = None
        self._slider = gui.add_slider(
            "Frame",
            min=0,
            max=1,
            step=1,
            initial_value=0,
            disabled=True,
            hint="Pick a frame (pauses the source)",
        )
        self._buttons = gui.add_button_group("Step", (_PREVIOUS, _PAUSE, _PLAY, _NEXT))
        self._info = gui.add_markdown("")
        self._hints = gui.add_markdown("")
        self._max = 1

        self._slider.on_update(self._picked)
        self._buttons.on_click(self._clicked)
        # ←/→ as the issue asks; viser's camera also turns while an arrow is held (50°/s, its
        # CameraControls.tsx), so P / N step without moving the view.
        steps: tuple[tuple[str, tuple[_StepKey, _StepKey], int], ...] = (
            ("Previous frame", ("arrowleft", "P"), -1),
            ("Next frame", ("arrowright", "N"), +1),
        )
        for label, keys, step in steps:
            for key in keys:
                command = gui.add_command(
                    label, hotkey=key, description=f"Timeline: one frame {'back' if step < 0 else 'on'}"
                )
                command.on_trigger(functools.partial(_step_on_trigger, on_step, step))
        self._actions: dict[str, Callable[[], None]] = {
            _PREVIOUS: lambda: on_step(-1),
            _NEXT: lambda: on_step(+1),
            _PLAY: on_play,
            _PAUSE: on_pause,
        }

    @staticmethod
    def _series(aligned: bool) -> tuple[viser.uplot.Series, ...]:
        # uPlot cannot range a series of NaN: without a fit the aligned series is hidden instead.
        return (
            viser.uplot.Series(label="frame"),
            viser.uplot.Series(label="error (m)", stroke="#dc2828", width=2),
            viser.uplot.Series(label="aligned (m)", stroke="#2870dc", width=2, show=aligned),
            viser.uplot.Series(
                label="jump",
                stroke="#f0b400",
                width=0,
                points=viser.uplot.Series_Points(show=True, size=9, fill="#f0b400", stroke="#7a5a00"),
            ),
            viser.uplot.Series(
                label="frame shown",
                stroke="#222222",
                width=0,
                points=viser.uplot.Series_Points(
                    show=True, size=12, fill="#ffffff", stroke="#222222", width=3
                ),
            ),
        )

    @staticmethod
    def _scales(last_frame: int, top_m: float) -> dict[str, viser.uplot.Scale]:
        # The x range is the slider's, so a frame sits above its place on the slider. The y range
        # is given too: uPlot's own ranging stops at the first NaN, and the jump series is NaN
        # wherever there is no jump.
        return {
            "x": viser.uplot.Scale(time=False, auto=False, range=(0.0, float(max(last_frame, 1)))),
            "y": viser.uplot.Scale(auto=False, range=(0.0, top_m)),
        }

    # --- from the viewer's refresh thread
    def set_frames(self, newest: int | None, shown: int | None) -> None:
        """The run's newest frame (None: none yet) and the frame the slider points at."""
        top = max(newest or 0, 1)
        if top != self._max:
            self._max = top
            self._slider.max = top
        if self._slider.disabled != (newest is None):
            self._slider.disabled = newest is None
        value = shown if shown is not None else (newest or 0)
        if self._slider.value != value:
            # viser's props class declares ``value`` as a plain field, hiding the handle's setter.
            self._slider.value = value  # type: ignore[misc]

    def set_errors(
        self,
        frames: np.ndarray,
        raw: np.ndarray,
        aligned: np.ndarray | None,
        jumps: list[Jump],
        shown: int | None = None,
    ) -> None:
        """The plot: error per frame (raw, aligned if fitted), the jumps and the frame the timeline
        shows (a ring), on the slider's x range."""
        count = len(raw)
        key = (count, self._max, aligned is not None, shown)
        if key == self._plotted and aligned is None:
            return
        self._plotted = key
        if count < 2:
            if self._plot.visible:
                self._plot.visible = False
            return
        keep = np.unique(np.linspace(0, count - 1, min(count, PLOT_POINTS)).round().astype(int))
        jump_frames = {j.frame for j in jumps}
        keep = np.union1d(
            keep, np.flatnonzero(np.isin(frames, [*jump_frames, -1 if shown is None else shown]))
        )
        if (aligned is not None) != self._aligned_shown:
            self._aligned_shown = aligned is not None
            self._plot.series = self._series(aligned=self._aligned_shown)
        aligned_values = aligned if aligned is not None else np.zeros(count)
        marked = np.where(np.isin(frames, list(jump_frames)), raw, np.nan)
        finite = raw[np.isfinite(raw)]
        top = max(
            float(finite.max()) if len(finite) else 0.0, float(np.nanmax(aligned_values)) if count else 0.0
        )
        # (the frames' own range where no input images came, and the slider has none)
        self._plot.scales = self._scales(max(self._max, int(frames.max())), _nice_top(top))
        ring = np.where(frames == (-1 if shown is None else shown), raw, np.nan)
        self._plot.data = (
            frames[keep].astype(np.float64),
            raw[keep],
            aligned_values[keep],
            marked[keep],
            ring[keep],
        )
        if not self._plot.visible:
            self._plot.visible = True

    def set_info(self, text: str) -> None:
        if self._info.content != text:
            self._info.content = text

    def set_hints(self, lines: list[str]) -> None:
        text = "  \n".join(f"⚠ {line}" for line in lines)
        text = f"**Hints**  \n{text}" if lines else ""
        if self._hints.content != text:
            self._hints.content = text

    @property
    def hints_text(self) -> str:
        return self._hints.content

    # --- handlers (viser's thread pool; event.client is None for our own assignments)
    def _picked(self, event: viser.GuiEvent[Any]) -> None:
        if event.client is not None:
            self._on_pick(int(event.target.value))

    def _clicked(self, event: viser.GuiEvent[Any]) -> None:
        action = self._actions.get(event.target.value)
        if action is not None:
            action()


def _nice_top(value: float) -> float:
    """A round upper bound for the error axis: 1, 2 or 5 × 10^n metres, at least 0.1 m."""
    value = max(value, 0.1) * 1.05
    base = 10.0 ** np.floor(np.log10(value))
    return float(next(m * base for m in (1.0, 2.0, 5.0, 10.0) if m * base >= value))
