"""Odometry figures: the reference VO against the exercise text's textbook pipeline.

Both run in this process, frame by frame, on the same KITTI PNGs (loaded first, so disk reads
are not timed), on ONE core: ``cv2.setNumThreads(1)``. Prints each pipeline's median time per
frame, their ratio, and each one's Sim(3) ATE with ground-truth and with unit scale; for the
reference also the ground-plane scale (camera 1.65 m above the road, pitch 0) figures. Asserts
nothing.

    .venv/bin/python bench/vo.py [--frames 300] [--data ../shared/data/kitti00_300f] [--detector fast]

Times are medians of the wall-clock and of the thread's CPU time per frame (the CPU time is
what a shared machine disturbs least), and the reference's means. ``bench/vo_table.py`` prints
the README's table.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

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
    UnitScale,
)
from visual_odom.trajectory import metrics
from visual_odom.trajectory.files import read_kitti

REPO = Path(__file__).resolve().parents[1]
KITTI_CAMERA_HEIGHT_M = 1.65
DATA = next(
    (up / "shared" / "data" for up in (REPO.parent, REPO.parents[1]) if (up / "shared" / "data").is_dir()),
    REPO.parent / "shared" / "data",
)
"""The shared data beside the repository (or beside its folder of worktrees)."""


def textbook_step(
    previous: np.ndarray, current: np.ndarray, corners: np.ndarray, camera_matrix: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exercise text's pipeline, one frame: 2,000 Shi-Tomasi corners, LK 21×21 on 3 levels,
    RANSAC 0.999 / 1 px, re-detect below 1,500 tracks. Returns the current camera's rotation and
    unit position in the previous camera, and the corners to track into the next frame."""
    tracked, status, _ = cv2.calcOpticalFlowPyrLK(
        previous, current, corners, None, winSize=(21, 21), maxLevel=3
    )
    ok = status.ravel() == 1
    essential, mask = cv2.findEssentialMat(corners[ok], tracked[ok], camera_matrix, cv2.RANSAC, 0.999, 1.0)
    _, rotation, translation, _ = cv2.recoverPose(
        essential, corners[ok], tracked[ok], camera_matrix, mask=mask
    )
    corners = tracked[ok] if ok.sum() >= 1500 else cv2.goodFeaturesToTrack(current, 2000, 0.01, 7)
    return rotation.T, -rotation.T @ translation.ravel(), corners


def chain(motions: list[tuple[np.ndarray, np.ndarray]], lengths_m: np.ndarray) -> np.ndarray:
    """Poses (camera k → camera 0) of per-frame motions scaled to ``lengths_m``."""
    poses = [np.eye(4)]
    for (rotation, direction), length in zip(motions, lengths_m, strict=True):
        relative = np.eye(4)
        relative[:3, :3], relative[:3, 3] = rotation, length * direction
        poses.append(poses[-1] @ relative)
    return np.array(poses)


def read_gray(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise SystemExit(f"cannot read {path}")
    return image


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--data", type=Path, default=DATA / "kitti00_300f")
    parser.add_argument("--detector", choices=DETECTOR_NAMES, default=OdometryParams().detector)
    args = parser.parse_args()

    cv2.setNumThreads(1)
    images = [read_gray(f) for f in sorted((args.data / "image_0").glob("*.png"))[: args.frames]]
    if len(images) < 3:
        raise SystemExit(f"{args.data}/image_0 holds {len(images)} PNGs: give --data a KITTI sequence folder")
    truth = read_kitti(args.data / "poses.txt")[: len(images)]
    camera = load_calibration(args.data / "calib.txt")
    true_path_m = metrics.path_length_m(truth)
    height, width = images[0].shape
    print(f"{len(images)} frames {width}×{height} of {args.data} ({true_path_m:.0f} m); "
          f"OpenCV {cv2.__version__}, cv2.setNumThreads(1): one core")  # fmt: skip

    # Reference: one odometry run; every scale policy integrates the same motions.
    odometry = MotionTracker(camera, OdometryParams(detector=args.detector))
    policies: dict[str, ScalePolicy] = {
        "gt": GroundTruthScale(truth[:, :3, 3]),
        "unit": UnitScale(),
        "ground": GroundPlaneScale(GroundPlaneParams(camera_height_m=KITTI_CAMERA_HEIGHT_M)),
    }
    integrators = {name: PoseIntegrator() for name in policies}
    reference: dict[str, list[np.ndarray]] = {name: [] for name in policies}
    reference_ms, reference_cpu_ms = [], []
    for image in images:
        start, start_cpu = time.perf_counter(), time.thread_time()
        motion = odometry.process(image)
        reference_ms.append((time.perf_counter() - start) * 1e3)
        reference_cpu_ms.append((time.thread_time() - start_cpu) * 1e3)
        for name, policy in policies.items():
            reference[name].append(integrators[name].update(motion, policy.scale_m(motion)))

    # Textbook: every frame integrated, with the true distance or 1 as its length.
    start, start_cpu = time.perf_counter(), time.thread_time()
    corners = cv2.goodFeaturesToTrack(images[0], 2000, 0.01, 7)
    textbook_ms = [(time.perf_counter() - start) * 1e3]
    textbook_cpu_ms = [(time.thread_time() - start_cpu) * 1e3]
    textbook_motions = []
    for previous, current in itertools.pairwise(images):
        start, start_cpu = time.perf_counter(), time.thread_time()
        rotation, direction, corners = textbook_step(previous, current, corners, camera.matrix)
        textbook_ms.append((time.perf_counter() - start) * 1e3)
        textbook_cpu_ms.append((time.thread_time() - start_cpu) * 1e3)
        textbook_motions.append((rotation, direction))
    true_steps = np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1)
    textbook_poses = {
        "gt": chain(textbook_motions, true_steps),
        "unit": chain(textbook_motions, np.ones_like(true_steps)),
    }

    ref_median, book_median = float(np.median(reference_ms)), float(np.median(textbook_ms))
    ref_cpu, book_cpu = float(np.median(reference_cpu_ms)), float(np.median(textbook_cpu_ms))
    print(
        f"{'pipeline':<10} {'median ms/frame':>16} {'CPU ms':>7} "
        f"{'ATE Sim3, gt scale':>19} {'ATE Sim3, unit':>15}"
    )
    for name, median, cpu, poses in (
        (f"reference ({args.detector})", ref_median, ref_cpu, {k: np.array(v) for k, v in reference.items()}),
        ("textbook", book_median, book_cpu, textbook_poses),
    ):
        gt_ate = metrics.ate_sim3_rmse_m(poses["gt"], truth)
        unit_ate = metrics.ate_sim3_rmse_m(poses["unit"], truth)
        print(f"{name:<10} {median:>16.2f} {cpu:>7.2f} {gt_ate:>17.3f} m {unit_ate:>13.3f} m")
    print(
        f"textbook / reference median time: {book_median / ref_median:.2f}× (CPU {book_cpu / ref_cpu:.2f}×); "
        f"reference mean {np.mean(reference_ms):.2f} ms/frame (CPU {np.mean(reference_cpu_ms):.2f})"
    )

    ground = np.array(reference["ground"])
    se3 = metrics.ate_se3_rmse_m(ground, truth)
    print(
        f"reference, ground-plane scale ({KITTI_CAMERA_HEIGHT_M} m, pitch 0, no ground truth): "
        f"scale_ratio {metrics.scale_ratio(ground, truth):.3f}, ATE SE3 {se3:.2f} m = "
        f"{100 * se3 / true_path_m:.2f} % of the path, "
        f"ATE Sim3 {metrics.ate_sim3_rmse_m(ground, truth):.2f} m"
    )
    gt_poses = np.array(reference["gt"])
    segments = ", ".join(f"{m:.0f}" for m in metrics.KITTI_SHORT_SEGMENTS_M)
    print(
        f"reference, gt scale, KITTI-devkit RPE over {segments} m: "
        f"{metrics.rpe_trans_pct(gt_poses, truth):.2f} %, "
        f"{metrics.rpe_rot_deg_per_100m(gt_poses, truth):.2f} °/100 m"
    )


if __name__ == "__main__":
    main()
