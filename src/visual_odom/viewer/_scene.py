"""The 3D scene: both trajectories as growing polylines, the current poses, the camera follow.

Following keeps the recent trajectory and the current pose (ground truth if any, else the
estimate; the frame chosen on the timeline while one is) where the tabs look: the scene's root
node moves so that the centre of the last ``FOLLOW_WINDOW`` points and the current pose sits at
the origin, and the viewer backs a tab's camera off when that stretch would not fit in it
(``follow_sphere``); it never zooms in, so each tab keeps its own orbit and zoom otherwise.

Everything is drawn in the display frame of ``_world`` (z up). A polyline is split into chunks
of ``CHUNK_SEGMENTS`` segments, one viser line-segments node each: per update only the open
chunk (at most ``CHUNK_SEGMENTS`` segments) is sent, closed chunks are never sent again, and a
4,500-frame run is 45 nodes per trajectory. Viser keeps the scene's newest state and replays it
to every tab that connects later, so a new tab gets the whole trajectory so far.

The "align" view moves the estimate's chunks with a node transform (rotation, translation and
uniform scale) instead of re-sending their points.
"""

from __future__ import annotations

import numpy as np
import viser
import viser.transforms as vtf

from ._legend import ESTIMATE_COLOR, FRAME_MARKER_COLOR, GROUND_TRUTH_COLOR, LayerKey
from ._trajectories import PastRun, TrackRead
from ._views import bounding_sphere
from ._world import camera_wxyz_in_display, optical_to_display

Color = tuple[int, int, int]
"""RGB, 0–255."""

CHUNK_SEGMENTS = 100
"""Segments per line-segments node."""
FOLLOW_WINDOW = 60
"""Points of the followed trajectory the follow camera keeps in view (6 s of KITTI at 10 Hz)."""
GT_FRUSTUM_M = 2.0
"""Depth of the current camera's frustum as drawn, metres."""
GRID_CELL_M = 5.0
GRID_SECTION_M = 50.0
PAST_RUN_COLORS = ((236, 140, 140), (243, 178, 178), (248, 208, 208))
"""The previous runs' estimates, newest first: the estimate's red, fading with age."""
_LINE_PIXELS = 3.0
_IDENTITY_WXYZ = np.array([1.0, 0.0, 0.0, 0.0])
WORLD = "/world"
"""Parent node of everything drawn in the display frame."""


class Polyline:
    """One trajectory as chunked line segments under ``name``; points are display-frame."""

    def __init__(self, scene: viser.SceneApi, name: str, color: Color) -> None:
        self._scene = scene
        self._name = name
        self._color = color
        self._chunks: list[viser.LineSegmentsHandle] = []
        self._points = np.zeros((0, 3))
        """Display-frame points drawn in this run (a full KITTI run is ~100 kB)."""
        self._generation: int | None = None
        self._transform: tuple[float, np.ndarray, np.ndarray] = (1.0, _IDENTITY_WXYZ, np.zeros(3))

    @property
    def count(self) -> int:
        """Points drawn in this run."""
        return len(self._points)

    @property
    def chunk_count(self) -> int:
        return len(self._chunks)

    def sent_segments(self) -> list[np.ndarray]:
        """Per chunk, the segments (S×2×3, display frame) last sent to the page."""
        return [np.asarray(chunk.points) for chunk in self._chunks]

    @property
    def drawn_scale(self) -> float | None:
        """The scale the drawn line is shown at (not 1 while an alignment applies); None if empty."""
        return float(np.ravel(self._chunks[0].scale)[0]) if self._chunks else None

    def drawn_points(self) -> np.ndarray:
        """The points as the page draws them: through the transform, before the world's offset."""
        scale, wxyz, position = self._transform
        drawn: np.ndarray = (
            scale * vtf.SO3(wxyz).apply(self._points) + position if len(self._points) else self._points
        )
        return drawn

    @property
    def last_point(self) -> np.ndarray | None:
        """The newest drawn point (display frame, before any transform)."""
        return self._points[-1].copy() if len(self._points) else None

    def next_read_start(self) -> int:
        """Where the next read of the track should start: the newest drawn point, to see it change."""
        return max(len(self._points) - 1, 0)

    def update(self, read: TrackRead) -> None:
        """Draw what is new in ``read`` (a read from ``next_read_start()``)."""
        if read.generation != self._generation:
            self.clear()
            self._generation = read.generation
            if read.start != 0:
                return  # a new run: the next read starts at its first point
        if len(read.positions) == 0:
            return
        new = optical_to_display(read.positions)
        first_changed = read.start
        if read.start < len(self._points) and np.array_equal(self._points[read.start], new[0]):
            first_changed += 1
        self._points = np.concatenate([self._points[: read.start], new])
        if first_changed < len(self._points):
            self._redraw_from(first_changed)

    def _redraw_from(self, first_changed: int) -> None:
        # Segment i joins points i and i+1; chunk k holds segments [k*N, (k+1)*N).
        segment_count = len(self._points) - 1
        if segment_count <= 0:
            return
        first_chunk = max(first_changed - 1, 0) // CHUNK_SEGMENTS
        last_chunk = (segment_count - 1) // CHUNK_SEGMENTS
        for k in range(first_chunk, last_chunk + 1):
            lo = k * CHUNK_SEGMENTS
            hi = min((k + 1) * CHUNK_SEGMENTS, segment_count)
            pts = self._points[lo : hi + 1]
            segments = np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)
            if k < len(self._chunks):
                self._chunks[k].points = segments
            else:
                scale, wxyz, position = self._transform
                self._chunks.append(
                    self._scene.add_line_segments(
                        f"{self._name}/chunk_{k:05d}",
                        segments,
                        self._color,
                        thickness=_LINE_PIXELS,
                        thickness_units="screen",
                        scale=scale,
                        wxyz=wxyz,
                        position=position,
                    )
                )

    @property
    def transform(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(scale, wxyz, position)`` the chunks are shown through (display frame)."""
        return self._transform

    def set_transform(self, scale: float, wxyz: np.ndarray, position: np.ndarray) -> None:
        """Show every chunk as ``p -> scale * R(wxyz) p + position`` (display frame)."""
        rotation, offset = np.asarray(wxyz, dtype=np.float64), np.asarray(position, dtype=np.float64)
        self._transform = (float(scale), rotation, offset)
        for chunk in self._chunks:
            chunk.scale = self._transform[0]
            chunk.wxyz = self._transform[1]
            chunk.position = self._transform[2]

    def clear(self) -> None:
        for chunk in self._chunks:
            chunk.remove()
        self._chunks = []
        self._points = np.zeros((0, 3))
        self._generation = None


class TrajectoryScene:
    """The scene: grid, axes, both polylines and current-pose markers, camera follow."""

    def __init__(self, server: viser.ViserServer, frustum_aspect: float = 2.0) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        server.initial_camera.position = (-35.0, -25.0, 30.0)
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        # Everything hangs under /world; following moves /world, never a tab's camera, so each
        # tab keeps its own orbit and no camera update can race the browser's own.
        self._world = scene.add_frame(f"{WORLD}", show_axes=False)
        self._world_scene = scene
        scene.add_grid(
            f"{WORLD}/grid",
            width=200.0,
            height=200.0,
            plane="xy",
            cell_size=GRID_CELL_M,
            section_size=GRID_SECTION_M,
            infinite_grid=True,
            fade_distance=400.0,
        )
        scene.add_frame(f"{WORLD}/origin", axes_length=2.0, axes_radius=0.08)
        self.ground_truth = Polyline(scene, f"{WORLD}/ground_truth", GROUND_TRUTH_COLOR)
        self.estimate = Polyline(scene, f"{WORLD}/estimate", ESTIMATE_COLOR)

        def frustum(name: str, scale: float, thickness: float, color: Color) -> viser.CameraFrustumHandle:
            return scene.add_camera_frustum(
                f"{WORLD}/{name}",
                fov=np.deg2rad(40.0),
                aspect=frustum_aspect,
                scale=scale,
                thickness=thickness,
                thickness_units="screen",
                color=color,
                visible=False,
            )

        self._gt_pose = frustum("ground_truth_pose", GT_FRUSTUM_M, 2.0, GROUND_TRUTH_COLOR)
        self._est_marker = scene.add_icosphere(
            f"{WORLD}/estimate_position", radius=0.6, color=ESTIMATE_COLOR, visible=False
        )
        self._frame_gt = frustum("timeline_ground_truth_pose", 2.4, 3.0, FRAME_MARKER_COLOR)
        self._frame_est = scene.add_icosphere(
            f"{WORLD}/timeline_estimate_position", radius=0.8, color=FRAME_MARKER_COLOR, visible=False
        )
        self._frame_marked = False
        self._extra_layers: set[LayerKey] = set()
        self._alignment: tuple[float, np.ndarray, np.ndarray] | None = None
        self.follow = True
        self._past: list[tuple[viser.LineSegmentsHandle, viser.LabelHandle]] = []
        self._past_shown: list[int] = []

    @property
    def past_runs_drawn(self) -> list[int]:
        """Run numbers of the previous runs drawn (faded), newest first."""
        return list(self._past_shown)

    def show_past_runs(self, runs: list[PastRun]) -> None:
        """Draw the previous runs' estimates, faded by age (oldest palest), each labelled with its ATE."""
        wanted = [past.run for past in reversed(runs)]
        if wanted == self._past_shown:
            return
        for line, label in self._past:
            line.remove()
            label.remove()
        self._past, self._past_shown = [], []
        scene = self._world_scene
        for age, past in enumerate(reversed(runs)):
            if len(past.positions) < 2:
                continue
            points = optical_to_display(past.positions)
            segments = np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)
            color = PAST_RUN_COLORS[min(age, len(PAST_RUN_COLORS) - 1)]
            line = scene.add_line_segments(
                f"{WORLD}/past_runs/run_{past.run}", segments, color, thickness=2.0, thickness_units="screen"
            )
            ate = "" if past.ate_m is None else f" · ATE {past.ate_m:.2f} m"
            # runs of similar code end at the same place: older labels sit further back along their line
            anchor = points[max(0, round((len(points) - 1) * (1.0 - 0.2 * age)))]
            label = scene.add_label(
                f"{WORLD}/past_runs/label_{past.run}",
                f"run {past.run}{ate}",
                position=anchor + np.array([0.0, 0.0, 1.0]),
            )
            self._past.append((line, label))
            self._past_shown.append(past.run)
        self.show_layer("previous_runs", bool(self._past_shown))

    # --- the legend's view of the scene
    def show_layer(self, key: LayerKey, shown: bool) -> None:
        """The hook for layers drawn elsewhere ("previous_runs", "points"): their legend entry
        shows while ``shown``."""
        if shown:
            self._extra_layers.add(key)
        else:
            self._extra_layers.discard(key)

    def layers_shown(self) -> set[LayerKey]:
        shown = set(self._extra_layers)
        if self.ground_truth.count:
            shown.add("ground_truth")
        if self.estimate.count:
            shown.add("estimate")
        if self._frame_marked:
            shown.add("frame_marker")
        return shown

    # --- the timeline's frame
    def mark_frame(
        self,
        gt_pose: tuple[np.ndarray, tuple[float, float, float, float]] | None,
        estimate: np.ndarray | None,
    ) -> None:
        """Mark one frame's poses (optical-frame ground-truth position and xyzw, estimated
        position), or nothing with both None."""
        self._frame_marked = gt_pose is not None or estimate is not None
        if gt_pose is not None:
            self._frame_gt.position = optical_to_display(gt_pose[0])
            self._frame_gt.wxyz = camera_wxyz_in_display(gt_pose[1])
        if self._frame_gt.visible != (gt_pose is not None):
            self._frame_gt.visible = gt_pose is not None
        if estimate is not None:
            self._frame_est.position = self._through_alignment(optical_to_display(estimate))
        if self._frame_est.visible != (estimate is not None):
            self._frame_est.visible = estimate is not None

    def drawn_points(self) -> np.ndarray:
        """Every trajectory point where the page draws it (world offset included), display frame."""
        points = np.concatenate([self.ground_truth.drawn_points(), self.estimate.drawn_points()])
        drawn: np.ndarray = points + self.world_offset
        return drawn

    def follow_sphere(self) -> tuple[np.ndarray, float]:
        """Centre and radius (page coordinates) of what following keeps in view: the points,
        and the current camera's frustum drawn ahead of its pose (seen cut off by the edge)."""
        centre, radius = bounding_sphere(self._follow_points())
        return centre + self.world_offset, radius + GT_FRUSTUM_M

    def _follow_points(self) -> np.ndarray:
        if self._frame_marked:
            marker = self._frame_gt if self._frame_gt.visible else self._frame_est
            return np.asarray(marker.position).reshape(1, 3)
        line = self.ground_truth if self.ground_truth.count else self.estimate
        recent = line.drawn_points()[-FOLLOW_WINDOW:]
        current = self._gt_pose.position if self._gt_pose.visible else self._newest_estimate()
        if current is None:
            return recent
        return np.concatenate([recent, np.asarray(current).reshape(1, 3)])

    @property
    def world_offset(self) -> np.ndarray:
        """Where the display frame's origin is drawn (it moves while following)."""
        return np.asarray(self._world.position)

    def update(
        self,
        ground_truth: TrackRead,
        estimate: TrackRead,
        gt_pose: tuple[np.ndarray, tuple[float, float, float, float]] | None,
    ) -> None:
        """Draw what is new; ``gt_pose`` is the newest ground-truth (optical position, xyzw)."""
        self.ground_truth.update(ground_truth)
        self.estimate.update(estimate)
        if gt_pose is not None and self.ground_truth.count:
            position, wxyz = optical_to_display(gt_pose[0]), camera_wxyz_in_display(gt_pose[1])
            shown = self._gt_pose
            if not (np.array_equal(shown.position, position) and np.array_equal(shown.wxyz, wxyz)):
                self._gt_pose.position, self._gt_pose.wxyz = position, wxyz
            if not self._gt_pose.visible:
                self._gt_pose.visible = True
        elif self._gt_pose.visible and not self.ground_truth.count:
            self._gt_pose.visible = False
        newest_est = self._newest_estimate()
        if newest_est is not None:
            if not np.array_equal(self._est_marker.position, newest_est):
                self._est_marker.position = newest_est
            if not self._est_marker.visible:
                self._est_marker.visible = True
        elif self._est_marker.visible:
            self._est_marker.visible = False
        if self.follow:
            points = self._follow_points()
            # nothing yet: the origin
            self._follow(bounding_sphere(points)[0] if len(points) else np.zeros(3))

    def _newest_estimate(self) -> np.ndarray | None:
        last = self.estimate.last_point
        return None if last is None else self._through_alignment(last)

    def _through_alignment(self, point: np.ndarray) -> np.ndarray:
        if self._alignment is None:
            return point
        scale, wxyz, position = self._alignment
        aligned: np.ndarray = scale * vtf.SO3(wxyz).apply(point) + position
        return aligned

    def set_frustum_aspect(self, aspect: float) -> None:
        """Width over height of the input images, for the ground-truth camera's frustum."""
        if abs(self._gt_pose.aspect - aspect) > 1e-3:
            self._gt_pose.aspect = aspect
            self._frame_gt.aspect = aspect

    def set_alignment(self, alignment: tuple[float, np.ndarray, np.ndarray] | None) -> None:
        """Show the estimate through a display-frame similarity ``(s, wxyz, t)``, or as is (None)."""
        self._alignment = alignment
        if alignment is None:
            self.estimate.set_transform(1.0, _IDENTITY_WXYZ, np.zeros(3))
        else:
            self.estimate.set_transform(*alignment)

    def _follow(self, target: np.ndarray) -> None:
        """Draw the display frame shifted so that ``target`` sits where the tabs look (the origin)."""
        offset = -np.asarray(target, dtype=np.float64)
        if not np.allclose(self._world.position, offset, atol=1e-4):
            self._world.position = offset

    def clear(self) -> None:
        self.ground_truth.clear()
        self.estimate.clear()
        self._gt_pose.visible = False
        self._est_marker.visible = False
