"""The report of one run, drawn with matplotlib (``Agg``: no display needed).

Positions are in camera 0's optical frame at frame 0 (x right, y down, z forward, metres); the
top view looks down on the road plane, x across and z ahead. Every figure in a legend is the
value ``scoring.score`` computes, under the same name that ``eval`` prints.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..trajectory import metrics
from ..types import StampedPose

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

ESTIMATE_COLOUR = "tab:red"
TRUTH_COLOUR = "tab:green"


class ReportTitle(NamedTuple):
    """What the title names: the solution, the bag and the scale policy."""

    solution: str
    bag: str
    scale: str
    """e.g. ``--scale gt`` or ``the solution's own`` (a file without a ``--scale`` option)."""

    def text(self) -> str:
        return f"{self.solution} on {self.bag} (scale: {self.scale})"


def _pyplot() -> ModuleType:
    """matplotlib's pyplot on the ``Agg`` backend (files only, never a window), imported when a
    report is drawn: at import it cost every ``visual-odom`` command 0.3 s of start-up."""
    import matplotlib

    matplotlib.use("Agg")  # before pyplot
    import matplotlib.pyplot as plt

    return plt


def _fmt(value: float | int | None, unit: str = "") -> str:
    if value is None:
        return "n/a"
    return f"{value:.3f}{unit}" if isinstance(value, float) else f"{value}{unit}"


def report_figure(
    estimated: Sequence[StampedPose],
    truth: Sequence[StampedPose],
    values: Mapping[str, float | int | None],
    title: ReportTitle,
    *,
    with_orientation: bool = False,
) -> Figure:
    """Top view, position error against distance travelled, RPE per segment; ``values`` are
    the run's metrics (``scoring.score``), quoted in the legends."""
    est = np.array([p.xyz for p in estimated], dtype=np.float64).reshape(-1, 3)
    ref = np.array([p.xyz for p in truth], dtype=np.float64).reshape(-1, 3)
    figure: Figure = _pyplot().figure(figsize=(15, 9.5), layout="constrained")
    grid = figure.add_gridspec(2, 2, width_ratios=(1.1, 1.0))
    top, error, segments = (
        figure.add_subplot(grid[:, 0]),
        figure.add_subplot(grid[0, 1]),
        figure.add_subplot(grid[1, 1]),
    )
    figure.suptitle(title.text(), fontsize=13)
    _top_view(top, est, ref)
    _error_against_distance(error, est, ref, values)
    _segments(segments, estimated, truth, values, with_orientation)
    return figure


def _top_view(ax: Axes, est: np.ndarray, ref: np.ndarray) -> None:
    ax.set_title("top view")
    ax.set_xlabel("x (m, right)")
    ax.set_ylabel("z (m, forward)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    if len(ref):
        ax.plot(ref[:, 0], ref[:, 2], color=TRUTH_COLOUR, lw=2, label="ground truth")
        ax.plot(est[:, 0], est[:, 2], color=ESTIMATE_COLOUR, lw=1.5, label="estimate (as published)")
        ax.plot(*ref[0, [0, 2]], "ko", ms=8, label="start")
        ax.plot(*ref[-1, [0, 2]], "s", color=TRUTH_COLOUR, mec="k", ms=8, label="end (ground truth)")
        ax.plot(*est[-1, [0, 2]], "s", color=ESTIMATE_COLOUR, mec="k", ms=8, label="end (estimate)")
        ax.legend(loc="best", fontsize=9)
    else:
        ax.text(0.5, 0.5, "no estimate paired with the ground truth", ha="center", transform=ax.transAxes)


def _error_against_distance(
    ax: Axes, est: np.ndarray, ref: np.ndarray, values: Mapping[str, float | int | None]
) -> None:
    ax.set_title("position error against distance travelled")
    ax.set_xlabel("distance travelled along the ground truth (m)")
    ax.set_ylabel("position error (m)")
    ax.grid(True, alpha=0.3)
    if len(ref) == 0:
        return
    distance = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref, axis=0), axis=1))])
    raw = np.linalg.norm(est - ref, axis=1)
    ax.plot(
        distance,
        raw,
        color="tab:gray",
        lw=1.2,
        label=f"raw, as published (RMSE {np.sqrt(np.mean(raw**2)):.3f} m, max {raw.max():.3f} m)",
    )
    for with_scale, key, colour in (
        (False, "ate_se3_rmse_m", "tab:blue"),
        (True, "ate_sim3_rmse_m", ESTIMATE_COLOUR),
    ):
        try:
            aligned = metrics.umeyama_alignment(est, ref, with_scale=with_scale).apply(est)
        except ValueError:
            continue
        name = "Sim(3)" if with_scale else "SE(3)"
        ax.plot(
            distance,
            np.linalg.norm(aligned - ref, axis=1),
            color=colour,
            lw=1.5,
            label=f"{name}-aligned: {key} {_fmt(values.get(key), ' m')}",
        )
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper left", fontsize=9)


def _segments(
    ax: Axes,
    estimated: Sequence[StampedPose],
    truth: Sequence[StampedPose],
    values: Mapping[str, float | int | None],
    with_orientation: bool,
) -> None:
    from .scoring import trajectory

    ax.set_title("relative error per segment (KITTI devkit style)")
    ax.set_xlabel("segment start: distance travelled (m)")
    ax.set_ylabel("translation error (% of segment length)")
    ax.grid(True, alpha=0.3)
    segments: list[metrics.SegmentError] = []
    if len(truth) >= 3:
        est, ref = trajectory(estimated, with_orientation), trajectory(truth, True)
        segments = metrics.segment_errors(est, ref)
        ref_xyz = metrics.positions_of(ref)
        distance = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref_xyz, axis=0), axis=1))])
    if not segments:
        ax.text(
            0.5,
            0.5,
            f"no segment: the drive is shorter than {min(metrics.KITTI_SHORT_SEGMENTS_M):g} m",
            ha="center",
            transform=ax.transAxes,
        )
        return
    for length in metrics.KITTI_SHORT_SEGMENTS_M:
        chosen = [s for s in segments if s.length_m == length]
        if chosen:
            starts = [distance[s.first] for s in chosen]
            ax.plot(
                starts,
                [100 * s.translation_m / s.length_m for s in chosen],
                "o-",
                ms=3,
                lw=1,
                label=f"{length:g} m segments ({len(chosen)})",
            )
    ax.axhline(
        values.get("rpe_trans_pct") or 0.0,
        color="k",
        ls="--",
        lw=1,
        label=f"mean: rpe_trans_pct {_fmt(values.get('rpe_trans_pct'), ' %')}"
        f"; rpe_rot_deg_per_100m {_fmt(values.get('rpe_rot_deg_per_100m'))}",
    )
    ax.set_ylim(bottom=0)
    ax.legend(loc="best", fontsize=9)


def write_figures(figure: Figure, out_dir: Path, stem: str = "report") -> list[Path]:
    """``report.png`` and ``report.svg`` in ``out_dir``; the figure is closed."""
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.svg"]
    try:
        figure.savefig(paths[0], dpi=100)
        figure.savefig(paths[1])
    finally:
        _pyplot().close(figure)
    return paths
