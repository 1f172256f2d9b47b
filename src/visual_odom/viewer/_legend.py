"""The scene's legend: what each colour is, shown for the layers the scene draws now.

Entries appear and go with their layer. A layer added by another part of the viewer (faded
"previous runs", 3D points) shows its entry by calling ``TrajectoryScene.show_layer(key, True)``
with one of the keys below; nothing else needs to know about the legend.
"""

from __future__ import annotations

import html
from collections.abc import Callable
from typing import Any, Literal, NamedTuple

import viser

LayerKey = Literal["ground_truth", "estimate", "frame_marker", "previous_runs", "points"]


class LegendEntry(NamedTuple):
    key: LayerKey
    label: str
    color: tuple[int, int, int]
    shape: Literal["line", "dot", "dashed"]


GROUND_TRUTH_COLOR = (30, 170, 60)
ESTIMATE_COLOR = (220, 40, 40)
FRAME_MARKER_COLOR = (240, 180, 0)
PREVIOUS_RUNS_COLOR = (236, 140, 140)
POINTS_COLOR = (90, 140, 230)

ENTRIES: tuple[LegendEntry, ...] = (
    LegendEntry("ground_truth", "Ground truth (frustum: current camera)", GROUND_TRUTH_COLOR, "line"),
    LegendEntry("estimate", "Estimate (dot: current position)", ESTIMATE_COLOR, "line"),
    LegendEntry("frame_marker", "Frame chosen on the timeline", FRAME_MARKER_COLOR, "dot"),
    LegendEntry("previous_runs", "Previous runs (faded, with their ATE)", PREVIOUS_RUNS_COLOR, "line"),
    LegendEntry("points", "3D points", POINTS_COLOR, "dot"),
)
"""In the order shown."""


def _swatch(entry: LegendEntry) -> str:
    r, g, b = entry.color
    if entry.shape == "dot":
        style = f"width:10px;height:10px;border-radius:50%;background:rgb({r},{g},{b});margin:0 7px"
    else:
        border = "dashed" if entry.shape == "dashed" else "solid"
        style = f"width:24px;height:0;border-top:3px {border} rgb({r},{g},{b})"
    return f'<span style="display:inline-block;vertical-align:middle;{style}"></span>'


def legend_html(shown: set[LayerKey], grid_cell_m: float, grid_section_m: float) -> str:
    """The legend for the layers in ``shown``, and the grid's scale."""
    rows = [
        f'<div data-legend="{e.key}" style="margin:2px 0">{_swatch(e)}&nbsp; {html.escape(e.label)}</div>'
        for e in ENTRIES
        if e.key in shown
    ]
    if not rows:
        rows = ['<div style="opacity:0.7">Nothing drawn yet: waiting for poses.</div>']
    rows.append(
        f'<div style="margin-top:4px;opacity:0.75">Grid: {grid_cell_m:g} m squares, bold '
        f"lines every {grid_section_m:g} m · x forward, y left, z up</div>"
    )
    return (
        '<div class="visual-odom-legend" style="font-size:0.8em;padding:0 0.75em">' + "".join(rows) + "</div>"
    )


class ViewPanel:
    """The "Scene" folder: the legend, following, fit all and top view."""

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        on_follow: Callable[[bool], None],
        on_fit: Callable[[viser.ClientHandle, bool], None],
        grid_cell_m: float,
        grid_section_m: float,
    ) -> None:
        self._grid = (grid_cell_m, grid_section_m)
        self._shown: set[LayerKey] | None = None
        self._html = gui.add_html(legend_html(set(), *self._grid))
        self.follow = gui.add_checkbox(
            "Follow camera", True, hint="Keep the recent trajectory and the current pose in view"
        )
        self._views = gui.add_button_group(
            "View", ("Fit all", "Top view"), hint="Frame every trajectory point"
        )
        self.follow.on_update(lambda event: on_follow(bool(event.target.value)))

        def clicked(event: viser.GuiEvent[Any]) -> None:
            if event.client is not None:
                on_fit(event.client, event.target.value == "Top view")

        self._views.on_click(clicked)

    def update(self, shown: set[LayerKey]) -> None:
        if shown != self._shown:
            self._shown = set(shown)
            self._html.content = legend_html(shown, *self._grid)

    @property
    def entries_shown(self) -> list[str]:
        """Labels of the legend's entries in the page, in order."""
        shown = self._shown or set()
        return [e.label for e in ENTRIES if e.key in shown]
