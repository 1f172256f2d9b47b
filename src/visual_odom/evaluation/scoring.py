"""Scoring a run: the metrics of an estimate against the ground truth, and the report files.

``score`` is a pure function of the paired trajectories (camera 0's optical frame at frame 0,
x right, y down, z forward, metres) and the run's timings; ``devkit_metrics`` adds the KITTI
devkit's t_rel/r_rel over its own 100–800 m segments; ``write_report`` puts both trajectories
(TUM and KITTI) and the matplotlib report (``report.py``: PNG and SVG) in a folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..trajectory import metrics
from ..trajectory.files import pose_of, write_kitti, write_tum
from ..types import StampedPose
from .report import ReportTitle, report_figure, write_figures

METRIC_KEYS = (
    "frames_total",
    "frames_estimated",
    "path_length_m",
    "ate_sim3_rmse_m",
    "ate_se3_rmse_m",
    "scale_ratio",
    "rpe_trans_pct",
    "rpe_rot_deg_per_100m",
    "vo_ms_per_frame_median",
    "wall_s",
)
"""The keys of ``visual-odom eval --json``, exactly."""


def trajectory(positions: Sequence[StampedPose], with_orientation: bool) -> np.ndarray:
    """N×4×4 poses, or N×3 positions when the orientations are not known (a HAL estimate is a
    point: the metrics then leave rotation errors out)."""
    if with_orientation:
        return np.array([pose_of(p) for p in positions]).reshape(-1, 4, 4)
    return np.array([p.xyz for p in positions], dtype=np.float64).reshape(-1, 3)


def score(
    estimated: Sequence[StampedPose],
    truth: Sequence[StampedPose],
    *,
    with_orientation: bool,
    frames_total: int,
    time_per_frame_ms: Sequence[float],
    wall_s: float,
) -> dict[str, float | int | None]:
    """The eval metrics; None where a metric cannot be computed (too few frames, no segment,
    no orientation). ``with_orientation``: every estimate carries its solution's orientation."""
    est, ref = trajectory(estimated, with_orientation), trajectory(truth, True)
    values: dict[str, float | int | None] = {
        "frames_total": frames_total,
        "frames_estimated": len(estimated),
        "vo_ms_per_frame_median": float(np.median(time_per_frame_ms)) if len(time_per_frame_ms) else None,
        "wall_s": round(wall_s, 3),
    }
    computations: dict[str, Callable[[], float]] = {
        "path_length_m": lambda: metrics.path_length_m(ref),
        "ate_sim3_rmse_m": lambda: metrics.ate_sim3_rmse_m(est, ref),
        "ate_se3_rmse_m": lambda: metrics.ate_se3_rmse_m(est, ref),
        "scale_ratio": lambda: metrics.scale_ratio(est, ref),
        "rpe_trans_pct": lambda: metrics.rpe_trans_pct(est, ref),
        "rpe_rot_deg_per_100m": lambda: metrics.rpe_rot_deg_per_100m(est, ref),
    }
    for key, compute in computations.items():
        try:
            value = float(compute())
        except (metrics.MetricUndefined, np.linalg.LinAlgError):  # n/a; a malformed trajectory surfaces
            value = math.nan
        values[key] = None if not math.isfinite(value) else value
    return {key: values[key] for key in METRIC_KEYS}


def format_table(values: dict[str, float | int | None]) -> str:
    width = max(map(len, values))
    rows = []
    for key, value in values.items():
        text = "n/a" if value is None else (f"{value:.4f}" if isinstance(value, float) else str(value))
        rows.append(f"{key:<{width}}  {text}")
    return "\n".join(rows)


KITTI_DEVKIT_SEGMENTS_M: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
"""The KITTI odometry devkit's segment lengths (its t_rel and r_rel)."""

DEVKIT_KEYS = ("t_rel_pct", "r_rel_deg_per_100m", "devkit_segments")


def devkit_metrics(
    estimated: Sequence[StampedPose], truth: Sequence[StampedPose], *, with_orientation: bool
) -> dict[str, float | str | None]:
    """The devkit's t_rel (%) and r_rel (deg/100 m) over the 100–800 m segments that fit in the
    drive, and which lengths those were (or why there are none)."""
    est, ref = trajectory(estimated, with_orientation), trajectory(truth, True)
    path = metrics.path_length_m(ref) if len(ref) >= 2 else 0.0
    segments = metrics.segment_errors(est, ref, KITTI_DEVKIT_SEGMENTS_M) if len(ref) >= 3 else []
    if not segments:
        return {
            "t_rel_pct": None,
            "r_rel_deg_per_100m": None,
            "devkit_segments": f"none: the drive ({path:.0f} m) is shorter than the devkit's 100 m segments",
        }
    lengths = sorted({s.length_m for s in segments})
    t_rel = 100.0 * float(np.mean([s.translation_m / s.length_m for s in segments]))
    r_rel = 100.0 * float(np.degrees(np.mean([s.rotation_rad / s.length_m for s in segments])))
    return {
        "t_rel_pct": t_rel,
        "r_rel_deg_per_100m": r_rel if math.isfinite(r_rel) else None,
        "devkit_segments": f"{len(segments)} of {', '.join(f'{v:g}' for v in lengths)} m"
        + ("" if len(lengths) == len(KITTI_DEVKIT_SEGMENTS_M) else f" (the drive is {path:.0f} m)"),
    }


def write_report(
    out_dir: Path,
    estimated: Sequence[StampedPose],
    truth: Sequence[StampedPose],
    values: dict[str, float | int | None],
    title: ReportTitle,
    *,
    with_orientation: bool = False,
) -> None:
    """``estimated.tum``/``groundtruth.tum``, ``estimated.kitti``/``groundtruth.kitti``, and
    ``report.png``/``report.svg`` (whose legends quote ``values``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, positions in (("estimated", estimated), ("groundtruth", truth)):
        write_tum(out_dir / f"{name}.tum", positions)
        write_kitti(out_dir / f"{name}.kitti", trajectory(positions, with_orientation=True))
    figure = report_figure(estimated, truth, values, title, with_orientation=with_orientation)
    write_figures(figure, out_dir)
