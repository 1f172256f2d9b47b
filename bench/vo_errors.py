"""Where the reference odometry's error against the truth comes from, keyframe step by step.

For every step (keyframe → frame) it compares the odometry's motion with the truth's relative
motion: the translation direction's horizontal and vertical angle and the rotation error about
each camera axis (degrees). Beside it runs an estimator that shares nothing with the odometry
but the images and the calibration: SIFT matches between consecutive frames, USAC essential
matrix, recoverPose. The part of an error both estimators make, ``sqrt(mean(a·b))``, cannot come
from the odometry's tracker, refinement or parameters: it is the truth's disagreement with what
the images and the calibration say, or a bias of every two-view estimate (which SIFT over 2 and
4 frames tests: such a bias shrinks as the baseline grows). Last, the ATE Sim(3) (gt scale) of
the odometry, of the SIFT chain, and between the two: how far apart two image-based estimates
are, against how far both are from the truth. Reads the truth (an analysis, never the
odometry); asserts nothing.

    .venv/bin/python bench/vo_errors.py [--sequence 00 07] [--detector shi-tomasi fast]

Measured (OpenCV 5.1, one-frame steps; odometry Shi-Tomasi, FAST alike): KITTI 07, horizontal
direction error 0.78° rms of which 0.72° shared with SIFT (correlation 0.90), vertical 0.33° /
0.30°, rotation 0.02° / 0.02° on every axis (correlation 0.82-0.96); KITTI 00, 1.03° / 1.02°,
0.59° / 0.57°, 0.04° / 0.04° (0.92-0.99). Shi-Tomasi and FAST differ by 0.12° of direction and
0.003° of rotation a step. ATE Sim(3): 07 0.046 m (SIFT chain 0.059 m, the two 0.030 m apart),
00 0.107 m (0.113 m, 0.030 m apart). SIFT over 1, 2, 4 frames: horizontal direction error 0.73,
0.67, 0.61° on 07 and 1.03, 0.99, 0.96° on 00, about -0.35° + (-0.12 to -0.05)·sideslip on both:
the offset (the truth's camera frame turned ~0.3° against the images' one, which no position
error follows from) does not shrink with the baseline, and most of the rest does not either.
What separates the odometry from the truth is thus mostly common to image-based estimates, not
tracker or estimator noise: the truth's local error, or the calibration (07's ATE moves by
0.005-0.009 m when the principal point moves 4 px, by 0.007-0.012 m when the focal length moves
0.5 %; 00's the other way for the principal point).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from visual_odom.calibration import load_calibration
from visual_odom.odometry import DETECTOR_NAMES, MotionTracker, OdometryParams
from visual_odom.trajectory import metrics
from visual_odom.trajectory.files import read_kitti

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vo import read_gray
from vo_table import DATA, SEQUENCES

QUANTITIES = ("horizontal direction", "vertical direction", "rotation x", "rotation y", "rotation z")
Step = tuple[int, int, np.ndarray, np.ndarray]
"""Keyframe index, frame index, rotation and unit direction of the frame in the keyframe."""


def step_error(truth: np.ndarray, step: Step) -> np.ndarray:
    """The step's errors against the truth (degrees, in ``QUANTITIES``' order)."""
    keyframe, frame, rotation, direction = step
    relative = np.linalg.inv(truth[keyframe]) @ truth[frame]
    true_direction = relative[:3, 3] / np.linalg.norm(relative[:3, 3])
    horizontal = np.arctan2(direction[0], direction[2]) - np.arctan2(true_direction[0], true_direction[2])
    vertical = np.arcsin(direction[1]) - np.arcsin(true_direction[1])
    rotation_error = cv2.Rodrigues(relative[:3, :3].T @ rotation)[0].ravel()
    return np.degrees(np.concatenate([[horizontal, vertical], rotation_error]))


def odometry_steps(images: list[np.ndarray], camera_matrix: np.ndarray, detector: str) -> list[Step]:
    """The reference odometry's valid motions."""
    tracker = MotionTracker(camera_matrix, OdometryParams(detector=detector))
    steps = []
    for image in images:
        motion = tracker.process(image)
        if motion.motion_estimate_valid:
            steps.append((motion.keyframe, motion.frame, motion.rotation, motion.direction))
    return steps


def sift_steps(features: list[tuple[Any, np.ndarray]], camera_matrix: np.ndarray, gap: int) -> list[Step]:
    """Motions from frame ``i - gap`` to frame ``i`` from SIFT matches (ratio test 0.8),
    USAC_ACCURATE 0.5 px; ``features``: each image's SIFT keypoints and descriptors."""
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    steps = []
    for frame in range(gap, len(features)):
        (points_a, descriptors_a), (points_b, descriptors_b) = features[frame - gap], features[frame]
        pairs = matcher.knnMatch(descriptors_a, descriptors_b, k=2)
        good = [m for m, n in pairs if m.distance < 0.8 * n.distance]
        a = np.float64([points_a[m.queryIdx].pt for m in good])
        b = np.float64([points_b[m.trainIdx].pt for m in good])
        essential, mask = cv2.findEssentialMat(a, b, camera_matrix, cv2.USAC_ACCURATE, 0.999, 0.5, 2000)
        _, rotation, translation, _ = cv2.recoverPose(essential, a, b, camera_matrix, mask=mask)
        position = -rotation.T @ translation.ravel()
        steps.append((frame - gap, frame, rotation.T, position / np.linalg.norm(position)))
    return steps


def sideslip_deg(truth: np.ndarray, step: Step) -> float:
    """The true translation's horizontal angle from the keyframe's optical axis (degrees)."""
    relative = np.linalg.inv(truth[step[0]]) @ truth[step[1]]
    return float(np.degrees(np.arctan2(relative[0, 3], relative[2, 3])))


def chained(steps: list[Step], truth: np.ndarray) -> np.ndarray:
    """N×4×4 poses of the steps chained with the true lengths; a frame without a step stays at
    its keyframe (as ``PoseIntegrator`` does)."""
    poses = np.tile(np.eye(4), (len(truth), 1, 1))
    by_frame = {step[1]: step for step in steps}
    keyframe_pose = np.eye(4)
    for frame in range(1, len(truth)):
        if frame in by_frame:
            keyframe, _, rotation, direction = by_frame[frame]
            relative = np.eye(4)
            relative[:3, :3] = rotation
            relative[:3, 3] = np.linalg.norm(truth[frame, :3, 3] - truth[keyframe, :3, 3]) * direction
            keyframe_pose = keyframe_pose @ relative
        poses[frame] = keyframe_pose
    return poses


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--detector", nargs="+", choices=DETECTOR_NAMES, default=list(DETECTOR_NAMES))
    parser.add_argument("--sequence", nargs="+", choices=sorted(SEQUENCES), default=sorted(SEQUENCES))
    parser.add_argument(
        "--data", type=Path, default=DATA, help=f"folder of the KITTI sequences (default {DATA})"
    )
    args = parser.parse_args()
    cv2.setNumThreads(1)
    for sequence in args.sequence:
        folder = args.data / SEQUENCES[sequence]
        images = [read_gray(f) for f in sorted((folder / "image_0").glob("*.png"))]
        truth = read_kitti(folder / "poses.txt")[: len(images)]
        camera_matrix = load_calibration(folder / "calib.txt").matrix
        sift = cv2.SIFT_create(4000)
        features = [sift.detectAndCompute(image, None) for image in images]
        reference = sift_steps(features, camera_matrix, 1)
        sift_errors = {step[1]: step_error(truth, step) for step in reference}
        sift_poses = chained(reference, truth)
        print(f"KITTI {sequence}: SIFT chain ATE Sim(3) {metrics.ate_sim3_rmse_m(sift_poses, truth):.3f} m")
        for gap in (1, 2, 4):
            longer = sift_steps(features, camera_matrix, gap)
            errors = np.array([step_error(truth, step) for step in longer])
            sideslips = np.array([sideslip_deg(truth, step) for step in longer])
            sane = np.abs(errors[:, 0]) < 5  # SIFT's rare flips
            slope, offset = np.polyfit(sideslips[sane], errors[sane, 0], 1)
            horizontal, vertical = np.sqrt(np.mean(errors[sane, :2] ** 2, axis=0))
            print(
                f"  SIFT over {gap} frame(s): direction error rms horizontal {horizontal:.3f}, "
                f"vertical {vertical:.3f} deg; horizontal = {slope:.3f}·sideslip {offset:+.3f} deg"
            )
        for detector in args.detector:
            steps = odometry_steps(images, camera_matrix, detector)
            poses = chained(steps, truth)
            # Only steps of one frame compare with SIFT's; its rare flips (> 5°) are left out.
            errors = {
                step[1]: step_error(truth, step)
                for step in steps
                if step[1] == step[0] + 1 and np.all(np.abs(sift_errors[step[1]][:2]) < 5)
            }
            ours = np.array(list(errors.values()))
            theirs = np.array([sift_errors[frame] for frame in errors])
            print(
                f"  {detector}: ATE Sim(3) {metrics.ate_sim3_rmse_m(poses, truth):.3f} m, "
                f"{metrics.ate_sim3_rmse_m(poses, sift_poses):.3f} m from the SIFT chain; "
                f"{len(errors)} steps (deg: rms, shared with SIFT, correlation)"
            )
            for index, quantity in enumerate(QUANTITIES):
                a, b = ours[:, index], theirs[:, index]
                shared = np.sqrt(max(0.0, float(np.mean(a * b))))
                print(
                    f"    {quantity:20s} {np.sqrt(np.mean(a**2)):.3f}  {shared:.3f}  "
                    f"{np.corrcoef(a, b)[0, 1]:.2f}"
                )


if __name__ == "__main__":
    main()
