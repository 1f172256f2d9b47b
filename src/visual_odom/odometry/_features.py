"""Corners spread over the image (Shi-Tomasi or FAST, bucketed) and their Lucas-Kanade tracks.

Bucketing keeps the strongest corners of every grid cell rather than of the whole image: the
weakly textured road keeps corners too (the ground-plane scale needs them) and no single
textured building dominates the geometry. Shi-Tomasi's quality level is relative to the best
corner of each cell (as goodFeaturesToTrack run per cell), not to the image's.

OpenCV's Python binding cannot hand a pyramid from ``buildOpticalFlowPyramid`` to
``calcOpticalFlowPyrLK`` (opencv/opencv#4777), so each LK call builds the pyramids it needs.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from ._types import OdometryParams

_LK_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.03)


class Tracks(NamedTuple):
    """Corner positions (N×2 float32 pixels) in the keyframe and in the latest frame; each
    corner's 3D position (N×3, keyframe optical frame, in units of the motion that brought the
    odometry to the keyframe; NaN until a motion triangulated it); and where the corner was
    first seen: that keyframe's optical centre and the ray through the corner (N×3 each, in the
    odometry's own frame: camera 0's optical frame, in the unit of the first motion)."""

    keyframe: np.ndarray
    latest: np.ndarray
    structure: np.ndarray
    anchor_centre: np.ndarray
    anchor_ray: np.ndarray

    @classmethod
    def empty(cls) -> Tracks:
        none = np.empty((0, 3))
        return cls(np.empty((0, 2), np.float32), np.empty((0, 2), np.float32), none, none, none)

    @property
    def size(self) -> int:
        return len(self.latest)

    def select(self, keep: np.ndarray) -> Tracks:
        return Tracks(*(column[keep] for column in self))

    def added(self, corners: np.ndarray, centre: np.ndarray, rays: np.ndarray) -> Tracks:
        """These tracks and new ``corners`` of the latest frame (not triangulated yet), seen
        from the optical centre ``centre`` (3) along ``rays`` (N×3), in the odometry's frame."""
        return Tracks(
            np.vstack([self.keyframe, corners]),
            np.vstack([self.latest, corners]),
            np.vstack([self.structure, np.full((len(corners), 3), np.nan)]),
            np.vstack([self.anchor_centre, np.broadcast_to(centre, (len(corners), 3))]),
            np.vstack([self.anchor_ray, rays]),
        )


def detect_corners(gray: np.ndarray, existing: np.ndarray, params: OdometryParams) -> np.ndarray:
    """New corners (N×2 float32) for the buckets that the ``existing`` points leave unfilled."""
    if params.detector == "shi-tomasi":
        candidates = _shi_tomasi_candidates(gray, params)
    else:
        candidates = _fast_candidates(gray, params)
    return _spread(candidates, existing, gray.shape, params)


def _bucket_grid(shape: tuple[int, ...], params: OdometryParams) -> tuple[int, int, int]:
    """Columns and rows of the bucket grid, and the number of corners each bucket holds."""
    height, width = shape
    cols, rows = -(-width // params.bucket_width), -(-height // params.bucket_height)
    return cols, rows, max(1, round(params.max_features / (cols * rows)))


def _bucket_of(points: np.ndarray, cols: int, params: OdometryParams) -> np.ndarray:
    row, col = points[:, 1] // params.bucket_height, points[:, 0] // params.bucket_width
    return np.asarray(row * cols + col, np.int64)


def _shi_tomasi_candidates(gray: np.ndarray, params: OdometryParams) -> np.ndarray:
    """Shi-Tomasi corners (goodFeaturesToTrack's minimum-eigenvalue score, local maxima), each
    at least ``quality_level`` times the best of its bucket, strongest first.

    Scored on the half-resolution image: 4× fewer pixels (the full-image score took ~3.5 ms of
    an 8 ms budget here) and still corners that LK follows; a corner's keyframe position is
    where it was found, so refining it with cornerSubPix changed no figure of the table (and
    took 0.3 ms)."""
    small = cv2.pyrDown(gray)
    score = cv2.cornerMinEigenVal(small, 3)
    peak = (score == cv2.dilate(score, np.ones((3, 3), np.uint8))) & (score >= params.min_eigenvalue)
    rows, cols_ = np.nonzero(peak)
    strength = score[rows, cols_]
    corners = np.column_stack([cols_, rows]).astype(np.float32) * 2 + 0.5
    cols, grid_rows, _ = _bucket_grid(gray.shape, params)
    bucket = _bucket_of(corners, cols, params)
    best = np.zeros(cols * grid_rows, np.float32)
    np.maximum.at(best, bucket, strength)
    keep = (strength >= params.quality_level * best[bucket]) & (strength >= params.min_eigenvalue)
    order = np.argsort(-strength[keep], kind="stable")
    strongest_first: np.ndarray = corners[keep][order]
    return strongest_first


def _fast_candidates(gray: np.ndarray, params: OdometryParams) -> np.ndarray:
    """FAST corners, strongest first."""
    keypoints = cv2.FastFeatureDetector.create(params.fast_threshold).detect(gray)
    if not keypoints:
        return np.empty((0, 2), np.float32)
    strongest_first = np.argsort([-kp.response for kp in keypoints], kind="stable")
    corners: np.ndarray = np.asarray(cv2.KeyPoint.convert(keypoints), np.float32)[strongest_first]
    return corners


def _spread(
    corners: np.ndarray, existing: np.ndarray, shape: tuple[int, ...], params: OdometryParams
) -> np.ndarray:
    """The strongest ``corners`` (given strongest first) that fill the buckets the ``existing``
    points leave unfilled, away from the border and from each other."""
    height, width = shape
    # A corner within a window of the border leaves the image (or the LK window) at once.
    margin = params.lk_window
    inside = np.all((corners >= margin) & (corners < np.array([width, height]) - margin), axis=1)
    corners = corners[inside]

    # No corner within ~min_distance of a track, and only the strongest of each small cell.
    step = params.min_distance
    cell = (corners // step).astype(np.int64)
    if len(existing):
        taken = np.zeros((height // step + 3, width // step + 3), np.uint8)
        track_cell = np.clip((existing // step).astype(np.int64) + 1, 0, np.array(taken.shape[::-1]) - 1)
        taken[track_cell[:, 1], track_cell[:, 0]] = 1
        free = cv2.dilate(taken, np.ones((3, 3), np.uint8))[cell[:, 1] + 1, cell[:, 0] + 1] == 0
        corners, cell = corners[free], cell[free]
    _, first = np.unique(cell[:, 1] * (width // step + 1) + cell[:, 0], return_index=True)
    corners = corners[np.sort(first)]

    # Bucketing: each bucket takes its strongest corners up to the cap, less the tracks it holds.
    cols, rows, cap = _bucket_grid(shape, params)
    buckets = _bucket_of(corners, cols, params)
    by_bucket = np.argsort(buckets, kind="stable")
    sorted_buckets = buckets[by_bucket]
    rank = np.arange(len(by_bucket)) - np.searchsorted(sorted_buckets, sorted_buckets)
    room = cap - np.bincount(_bucket_of(existing, cols, params), minlength=cols * rows)[sorted_buckets]
    new: np.ndarray = corners[np.sort(by_bucket[rank < room])]
    return new


def track_corners(
    previous: np.ndarray, current: np.ndarray, tracks: Tracks, params: OdometryParams
) -> Tracks:
    """The tracks found again in ``current``: pyramidal LK forwards, then backwards as a check.

    The backward pass starts where a consistent track must land, its position in ``previous``,
    so it searches the full-resolution image only (no pyramid): a forward error beyond the LK
    window does not come back within ``fb_threshold`` either. That took ~1 ms off a frame (of
    ~8); the figures of the README table moved by up to ±0.01 m, both ways.
    """
    if not tracks.size:
        return tracks
    window, levels = (params.lk_window, params.lk_window), params.lk_levels
    forward, status, _ = cv2.calcOpticalFlowPyrLK(
        previous, current, tracks.latest, None, winSize=window, maxLevel=levels, criteria=_LK_CRITERIA
    )
    backward, status_back, _ = cv2.calcOpticalFlowPyrLK(
        current, previous, forward, tracks.latest.copy(), winSize=window, maxLevel=0,
        criteria=_LK_CRITERIA, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )  # fmt: skip
    height, width = current.shape
    keep = (
        (status.ravel() == 1)
        & (status_back.ravel() == 1)
        & (np.linalg.norm(backward - tracks.latest, axis=1) < params.fb_threshold)
        & np.all((forward >= 0) & (forward <= np.array([width - 1, height - 1])), axis=1)
    )
    return tracks.select(keep)._replace(latest=forward[keep])
