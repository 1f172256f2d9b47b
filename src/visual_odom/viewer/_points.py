"""The newest 3D points of ``/webgui/points`` in the scene, bounded, behind a checkbox.

Clouds arrive in the estimates' frame (camera 0's optical frame) and are drawn in the display
frame under ``/world``, with the estimate's "align" transform (on their parent frame). The
newest ``MAX_POINTS`` are kept. They are drawn in chunks of ``CHUNK_POINTS``: a new cloud sends
only the open chunk, and the oldest points go with the oldest chunk (or its first part), so a
cloud at every frame does not send all 20,000 points again. A run of the estimate that
restarts clears them.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np
import viser

from ..bus.points import decode_cloud
from ._world import optical_to_display

log = logging.getLogger(__name__)

MAX_POINTS = 20_000
CHUNK_POINTS = 2_000
"""Drawn as one scene node. All the points were sent as one, again at each refresh with a new
cloud (the reference sends one each frame): the lockstep run with the viewer lost 8 % of its
frames per second to that (bench/viewer.py, reference against reference-no-points)."""
POINT_SIZE_M = 0.12
POINTS_COLOR = (60, 110, 230)
"""Colour of points published without colours."""
NAME = "/world/points"

Transform = tuple[float, np.ndarray, np.ndarray]
"""``(scale, wxyz, position)`` of a display-frame similarity."""


@dataclass
class _Chunk:
    handle: viser.PointCloudHandle
    points: np.ndarray
    colors: np.ndarray


class PointsLayer:
    """The point cloud chunks and their "Show 3D points" checkbox (in the current GUI container).

    ``offer`` runs on the bus thread and only stores; ``refresh`` draws (the refresh thread).
    """

    def __init__(self, server: viser.ViserServer) -> None:
        self._scene = server.scene
        self._lock = threading.Lock()
        self._pending: deque[tuple[np.ndarray, np.ndarray]] = deque()
        """Offered, not drawn yet (at most ``MAX_POINTS``)."""
        self._pending_count = 0
        self._chunks: deque[_Chunk] = deque()
        """Drawn, oldest first; the last one is open (fewer than ``CHUNK_POINTS`` points)."""
        self._drawn = 0
        self._names = 0
        self._generation: int | None = None
        self._transform: Transform | None = None
        self._frame: viser.FrameHandle | None = None
        self._bad_logged = False
        self.checkbox = server.gui.add_checkbox("Show 3D points", initial_value=True)

    @property
    def count(self) -> int:
        """Points kept (at most ``MAX_POINTS`` once drawn)."""
        with self._lock:
            return self._drawn + self._pending_count

    @property
    def visible(self) -> bool:
        """Whether the cloud is drawn now (points kept and the checkbox ticked)."""
        return self._frame is not None and self._frame.visible

    def drawn_points(self) -> np.ndarray:
        """The points drawn, oldest first (display frame, before the transform)."""
        chunks = list(self._chunks)
        return np.concatenate([c.points for c in chunks]) if chunks else np.zeros((0, 3), np.float32)

    def drawn_colors(self) -> np.ndarray:
        chunks = list(self._chunks)
        return np.concatenate([c.colors for c in chunks]) if chunks else np.zeros((0, 3), np.uint8)

    def offer(self, raw: bytes) -> None:
        """Keep a raw CDR PointCloud2's points (display frame); the oldest go past ``MAX_POINTS``."""
        try:
            xyz, rgb = decode_cloud(raw)
        except ValueError as err:
            if not self._bad_logged:
                log.error("%s skipped: %s", NAME, err)
                self._bad_logged = True
            return
        points = optical_to_display(xyz[-MAX_POINTS:]).astype(np.float32)
        colors = (
            np.broadcast_to(np.array(POINTS_COLOR, np.uint8), points.shape)
            if rgb is None
            else rgb[-MAX_POINTS:]
        )
        with self._lock:
            self._pending.append((points, colors))
            self._pending_count += len(points)
            while self._pending_count > MAX_POINTS:
                self._pending_count -= len(self._pending.popleft()[0])

    def clear(self) -> None:
        """Drop every point (the refresh thread)."""
        with self._lock:
            self._pending.clear()
            self._pending_count = 0
        while self._chunks:
            self._chunks.popleft().handle.remove()
        self._drawn = 0

    def refresh(self, generation: int, transform: Transform) -> None:
        """Draw what came; ``generation`` of the estimate's run (a new one clears the points),
        ``transform``: the estimate's display transform, which the points follow."""
        if generation != self._generation:
            if self._generation is not None:
                self.clear()
            self._generation = generation
        with self._lock:
            new = list(self._pending)
            self._pending.clear()
            self._pending_count = 0
        if new:
            self._draw(np.concatenate([p for p, _ in new]), np.concatenate([c for _, c in new]))
        if self._frame is None:
            return
        if self._transform is None or not _same(self._transform, transform):
            self._frame.scale, self._frame.wxyz, self._frame.position = transform
            self._transform = transform
        visible = bool(self.checkbox.value) and self._drawn > 0
        if self._frame.visible != visible:
            self._frame.visible = visible

    def _draw(self, points: np.ndarray, colors: np.ndarray) -> None:
        """Add ``points`` to the open chunk and new ones; drop the oldest past ``MAX_POINTS``."""
        if len(points) == 0:
            return
        if self._frame is None:
            self._frame = self._scene.add_frame(NAME, show_axes=False)
        reused: _Chunk | None = None
        if self._chunks and len(self._chunks[-1].points) < CHUNK_POINTS:
            reused = self._chunks.pop()
            self._drawn -= len(reused.points)
            points = np.concatenate([reused.points, points])
            colors = np.concatenate([reused.colors, colors])
        for start in range(0, len(points), CHUNK_POINTS):
            part, part_colors = points[start : start + CHUNK_POINTS], colors[start : start + CHUNK_POINTS]
            if reused is not None:  # the open chunk grows: sent again, alone
                reused.points, reused.colors = part, part_colors
                reused.handle.points, reused.handle.colors = part, part_colors
                chunk, reused = reused, None
            else:
                self._names += 1
                handle = self._scene.add_point_cloud(
                    f"{NAME}/{self._names}", part, part_colors, point_size=POINT_SIZE_M, precision="float32"
                )
                chunk = _Chunk(handle, part, part_colors)
            self._chunks.append(chunk)
            self._drawn += len(part)
        while self._drawn > MAX_POINTS:
            oldest = self._chunks[0]
            excess = self._drawn - MAX_POINTS
            if excess >= len(oldest.points):
                self._chunks.popleft().handle.remove()
                self._drawn -= len(oldest.points)
                continue
            oldest.points, oldest.colors = oldest.points[excess:], oldest.colors[excess:]
            oldest.handle.points, oldest.handle.colors = oldest.points, oldest.colors
            self._drawn -= excess


def _same(a: Transform, b: Transform) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
