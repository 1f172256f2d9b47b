"""The motion-only bundle adjustment that refines each two-view motion on the tracks' map."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from visual_odom.calibration import load_calibration
from visual_odom.odometry import MotionTracker, OdometryParams
from visual_odom.odometry._refine import rays, refine_pose, triangulate_midpoints

FOCAL_PX = 718.0


def _angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(rotation)[0])))


def _project(points: np.ndarray) -> np.ndarray:
    return points[:, :2] / points[:, 2:]


def test_midpoints_of_two_rays_are_the_point_they_see() -> None:
    rng = np.random.default_rng(1)
    points = rng.uniform([-10, -3, 5], [10, 3, 40], (50, 3))
    centre_a, centre_b = np.zeros(3), np.array([0.3, 0.0, 2.0])
    triangulated, valid = triangulate_midpoints(
        np.broadcast_to(centre_a, points.shape), points - centre_a, centre_b, 2.5 * (points - centre_b), 1e-3
    )
    assert valid.all()
    np.testing.assert_allclose(triangulated, points, atol=1e-9)
    # Parallel rays (no baseline across them) and points behind a camera are not valid.
    _, parallel = triangulate_midpoints(np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([1.0, 0, 0]),
                                        np.array([[0, 0, 1.0]]), 1e-3)  # fmt: skip
    _, behind = triangulate_midpoints(np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.array([1.0, 0, 0]),
                                      np.array([[1.0, 0, 1.0]]), 1e-3)  # fmt: skip
    assert not parallel[0] and not behind[0]


def _scene(rng: np.random.Generator, noise_px: float = 0.2) -> dict[str, np.ndarray]:
    """300 points in front of a keyframe camera, a camera 1 m forward and turned 2°; rays of
    both with pixel noise, and the points as a map with errors of a longer baseline."""
    points = rng.uniform([-15, -2, 5], [15, 2, 60], (300, 3))
    rotation = cv2.Rodrigues(np.radians([0.2, 2.0, -0.1]))[0]  # current camera → keyframe
    translation = np.array([0.04, -0.01, 1.0])
    noise = noise_px / FOCAL_PX
    keyframe = rays(_project(points) + rng.normal(0, noise, (300, 2)))
    current = rays(_project((points - translation) @ rotation) + rng.normal(0, noise, (300, 2)))
    mapped = rng.random(300) < 0.7
    depth_error = 1 + rng.normal(0, 0.003, 300)  # a few baselines of parallax: ~0.3 % in depth
    return {
        "rotation": rotation,
        "translation": translation,
        "keyframe": keyframe,
        "current": current,
        "mapped": mapped,
        "map": (points * depth_error[:, None])[mapped],
    }


def test_the_refinement_finds_the_pose_map_and_epipolar_lines_agree_on() -> None:
    scene = _scene(np.random.default_rng(2))
    start_rotation = scene["rotation"] @ cv2.Rodrigues(np.radians([0.1, -0.3, 0.1]))[0]
    start_translation = 1.2 * cv2.Rodrigues(np.radians([0.0, 2.0, 1.0]))[0] @ scene["translation"]
    refined = refine_pose(
        start_rotation,
        start_translation,
        keyframe_rays=scene["keyframe"],
        current_rays=scene["current"],
        mapped=scene["mapped"],
        points=scene["map"],
        min_points=20,
    )
    assert refined is not None
    rotation, translation = refined
    assert _angle_deg(scene["rotation"].T @ rotation) < 0.02
    assert np.linalg.norm(translation - scene["translation"]) < 0.01 * np.linalg.norm(scene["translation"])


def test_outliers_beyond_three_sigma_do_not_pull_the_pose() -> None:
    rng = np.random.default_rng(3)
    scene = _scene(rng)
    moved = scene["map"].copy()
    moved[:20] += rng.normal(0, 2.0, (20, 3))  # a moving car, or tracks that slid
    refined = refine_pose(
        scene["rotation"],
        scene["translation"],
        keyframe_rays=scene["keyframe"],
        current_rays=scene["current"],
        mapped=scene["mapped"],
        points=moved,
        min_points=20,
    )
    assert refined is not None
    assert _angle_deg(scene["rotation"].T @ refined[0]) < 0.02


def test_too_few_map_points_leave_the_two_view_motion() -> None:
    scene = _scene(np.random.default_rng(4))
    few = np.zeros(300, bool)
    few[:10] = True
    points = scene["map"][: np.count_nonzero(few)]
    assert (
        refine_pose(
            scene["rotation"],
            scene["translation"],
            keyframe_rays=scene["keyframe"],
            current_rays=scene["current"],
            mapped=few,
            points=points,
            min_points=20,
        )
        is None
    )


def test_the_tracker_refines_once_tracks_have_two_keyframes(kitti_dir: Path) -> None:
    """The first motion has no map (every track was first seen at its keyframe): it is the
    two-view one; later ones move by the refinement, a little."""
    images = [
        cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted((kitti_dir / "image_0").glob("*.png"))[:8]
    ]
    camera = load_calibration(kitti_dir / "calib.txt")
    refining, two_view = MotionTracker(camera), MotionTracker(camera, OdometryParams(map_refinement=False))
    motions = [(refining.process(image), two_view.process(image)) for image in images]
    first, first_two_view = motions[1]
    np.testing.assert_array_equal(first.rotation, first_two_view.rotation)
    np.testing.assert_array_equal(first.direction, first_two_view.direction)
    later, later_two_view = motions[-1]
    assert later.motion_estimate_valid and later_two_view.motion_estimate_valid
    difference = _angle_deg(later_two_view.rotation.T @ later.rotation)
    assert 0 < difference < 0.2
    assert later.relative_scale == pytest.approx(later_two_view.relative_scale, rel=0.05)
