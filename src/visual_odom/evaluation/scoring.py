"""Scoring a run: the metrics of an estimate against the ground truth, and the report files.

``score`` is a pure function of the paired trajectories (camera 0's optical frame at frame 0,
x right, y down, z forward, metres) and the run's timings; ``write_report`` puts both
trajectories (TUM and KITTI) and a PNG (top view and error over frames) in a folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from ..trajectory import metrics
from ..trajectory.files import pose_of, write_kitti, write_tum
from ..types import StampedPose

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
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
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


def write_report(out_dir: Path, estimated: Sequence[StampedPose], truth: Sequence[StampedPose]) -> None:
    """``estimated.tum``/``groundtruth.tum``, ``estimated.kitti``/``groundtruth.kitti`` and ``report.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, positions in (("estimated", estimated), ("groundtruth", truth)):
        write_tum(out_dir / f"{name}.tum", positions)
        write_kitti(out_dir / f"{name}.kitti", trajectory(positions, with_orientation=True))
    cv2.imwrite(str(out_dir / "report.png"), report_image(estimated, truth))


def report_image(estimated: Sequence[StampedPose], truth: Sequence[StampedPose]) -> np.ndarray:
    """Top view (x right, z up the page) of both trajectories and the position error per frame."""
    est = np.array([p.xyz for p in estimated], dtype=np.float64).reshape(-1, 3)
    ref = np.array([p.xyz for p in truth], dtype=np.float64).reshape(-1, 3)
    canvas = np.full((600, 1200, 3), 255, np.uint8)
    cv2.putText(canvas, "top view: ground truth (green), estimate (red)", (20, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1)
    cv2.putText(canvas, "position error per frame (m)", (620, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1)
    if len(ref):
        both = np.vstack([est[:, [0, 2]], ref[:, [0, 2]]])
        low, high = both.min(axis=0), both.max(axis=0)
        span = float(max(high[0] - low[0], high[1] - low[1], 1e-6))

        def to_pixels(xz: np.ndarray) -> np.ndarray:
            scaled = (xz - low) / span * 500
            return np.stack([50 + scaled[:, 0], 560 - scaled[:, 1]], axis=1).astype(np.int32)

        cv2.polylines(canvas, [to_pixels(ref[:, [0, 2]])], False, (0, 160, 0), 2)
        cv2.polylines(canvas, [to_pixels(est[:, [0, 2]])], False, (0, 0, 220), 2)
        errors = np.linalg.norm(est - ref, axis=1)
        top = float(max(errors.max(), 1e-6))
        xs = 620 + np.arange(len(errors)) * 540 / max(len(errors) - 1, 1)
        ys = 560 - errors / top * 500
        cv2.polylines(canvas, [np.stack([xs, ys], axis=1).astype(np.int32)], False, (0, 0, 220), 2)
        cv2.putText(canvas, f"max {top:.2f} m", (620, 55), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    return canvas
