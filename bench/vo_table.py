"""The README's odometry table: detector × scale policy × sequence, on the shared KITTI data.

Runs the reference odometry (no ROS) on every sequence once per detector, and integrates the
same motions with each scale policy: ``gt`` (true keyframe distances) and ``ground`` (road plane,
camera 1.65 m above it, pitch 0: nothing of the truth). The exercise text's textbook pipeline
(``bench/vo.py``) runs beside it, with gt scale. One core (``cv2.setNumThreads(1)``); images are
loaded first, so disk reads are not timed. Prints one row per run, with the median wall-clock
and the median CPU time of a frame (the CPU time is what a shared machine disturbs least);
asserts nothing.

    .venv/bin/python bench/vo_table.py [--detector shi-tomasi fast] [--set NAME=VALUE ...]

``--set`` overrides an ``OdometryParams`` or ``GroundPlaneParams`` field (a sweep's knob).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections.abc import Callable
from dataclasses import fields
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np

from visual_odom.calibration import load_calibration
from visual_odom.odometry import (
    DETECTOR_NAMES,
    GroundPlaneParams,
    GroundPlaneScale,
    GroundTruthScale,
    MotionTracker,
    OdometryParams,
    PoseIntegrator,
    ScalePolicy,
)
from visual_odom.trajectory import metrics
from visual_odom.trajectory.files import read_kitti

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vo import chain, read_gray, textbook_step

REPO = Path(__file__).resolve().parents[1]
DATA = next(
    (d for d in (REPO.parent / "shared" / "data", REPO.parents[1] / "shared" / "data") if d.is_dir()),
    Path("data"),
)
"""The shared data beside the repository (or beside the folder of worktrees)."""
SEQUENCES = {"00": "kitti00_300f", "07": "kitti07_160f"}
KITTI_CAMERA_HEIGHT_M = 1.65
T_ = TypeVar("T_")


def overrides(pairs: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``NAME=VALUE`` pairs split into OdometryParams and GroundPlaneParams keyword arguments."""
    odometry: dict[str, Any] = {}
    ground: dict[str, Any] = {}
    kinds = {f.name: (odometry, type(getattr(OdometryParams(), f.name))) for f in fields(OdometryParams)}
    defaults = GroundPlaneParams(KITTI_CAMERA_HEIGHT_M)
    kinds |= {f.name: (ground, type(getattr(defaults, f.name))) for f in fields(GroundPlaneParams)}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if name not in kinds:
            raise SystemExit(f"--set {pair}: no parameter {name!r}; one of {', '.join(sorted(kinds))}")
        target, kind = kinds[name]
        target[name] = (value.lower() in ("1", "true", "yes")) if kind is bool else kind(value)
    return odometry, ground


def timed(step: Callable[[], T_], wall_ms: list[float], cpu_ms: list[float]) -> T_:
    """``step()``, its wall-clock and its thread CPU time appended (ms)."""
    wall, cpu = time.perf_counter(), time.thread_time()
    result = step()
    wall_ms.append((time.perf_counter() - wall) * 1e3)
    cpu_ms.append((time.thread_time() - cpu) * 1e3)
    return result


def row(
    label: tuple[str, str, str], poses: np.ndarray, truth: np.ndarray, ms: tuple[list[float], list[float]]
) -> str:
    """A table row: ``label`` is detector, scale policy and sequence; ``ms``: wall and CPU times."""
    detector, scale, sequence = label
    se3 = metrics.ate_se3_rmse_m(poses, truth)
    pct = 100 * se3 / metrics.path_length_m(truth)
    return (
        f"| {detector} | {scale} | {sequence} | {metrics.ate_sim3_rmse_m(poses, truth):.3f} | {se3:.3f} | "
        f"{pct:.2f} | {metrics.scale_ratio(poses, truth):.3f} | "
        f"{np.median(ms[0]):.2f} | {np.median(ms[1]):.2f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--detector", nargs="+", choices=DETECTOR_NAMES, default=list(DETECTOR_NAMES))
    parser.add_argument("--sequence", nargs="+", choices=sorted(SEQUENCES), default=sorted(SEQUENCES))
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE")
    parser.add_argument(
        "--data", type=Path, default=DATA, help=f"folder of the KITTI sequences (default {DATA})"
    )
    parser.add_argument("--no-textbook", action="store_true", help="skip the textbook pipeline (sweeps)")
    args = parser.parse_args()
    odometry_overrides, ground_overrides = overrides(args.set)

    cv2.setNumThreads(1)
    print(
        f"OpenCV {cv2.__version__}, cv2.setNumThreads(1): one core; overrides: {' '.join(args.set) or 'none'}"
    )
    print(
        "| detector | scale | seq | ATE Sim(3) m | ATE SE(3) m | % of path | scale ratio "
        "| ms/frame | CPU ms/frame |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for sequence in args.sequence:
        folder = args.data / SEQUENCES[sequence]
        images = [read_gray(f) for f in sorted((folder / "image_0").glob("*.png"))]
        if len(images) < 3:
            raise SystemExit(f"{folder}/image_0 holds {len(images)} PNGs: the shared KITTI data is missing")
        truth = read_kitti(folder / "poses.txt")[: len(images)]
        camera = load_calibration(folder / "calib.txt")
        for detector in args.detector:
            tracker = MotionTracker(camera, OdometryParams(detector=detector, **odometry_overrides))
            ground = GroundPlaneParams(KITTI_CAMERA_HEIGHT_M, **ground_overrides)
            policies: dict[str, ScalePolicy] = {
                "gt": GroundTruthScale(truth[:, :3, 3]),
                "ground": GroundPlaneScale(ground),
            }
            integrators = {name: PoseIntegrator() for name in policies}
            poses: dict[str, list[np.ndarray]] = {name: [] for name in policies}
            times: tuple[list[float], list[float]] = ([], [])
            for image in images:
                motion = timed(partial(tracker.process, image), *times)
                for name, policy in policies.items():
                    poses[name].append(integrators[name].update(motion, policy.scale_m(motion)))
            for name in policies:
                print(
                    row((detector, name, sequence), np.array(poses[name]), truth, times),
                    flush=True,
                )
        if not args.no_textbook:
            book_ms: tuple[list[float], list[float]] = ([], [])
            corners = timed(partial(cv2.goodFeaturesToTrack, images[0], 2000, 0.01, 7), *book_ms)
            motions = []
            for previous, current in itertools.pairwise(images):
                step = partial(textbook_step, previous, current, corners, camera.matrix)
                rotation, direction, corners = timed(step, *book_ms)
                motions.append((rotation, direction))
            steps = np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1)
            print(
                row(("textbook", "gt", sequence), chain(motions, steps), truth, book_ms),
                flush=True,
            )


if __name__ == "__main__":
    main()
