"""The newest 3D points of ``/webgui/points`` in the scene, bounded, behind a checkbox.

Clouds arrive in the estimates' frame (camera 0's optical frame) and are drawn in the display
frame under ``/world``, with the estimate's "align" transform. The newest ``MAX_POINTS`` are
kept: the oldest clouds drop out whole. A run of the estimate that restarts clears them.
"""

from __future__ import annotations

import logging
import threading
from collections import deque

import numpy as np
import viser

from ..bus.points import decode_cloud
from ._world import optical_to_display

log = logging.getLogger(__name__)

MAX_POINTS = 20_000
POINT_SIZE_M = 0.12
POINTS_COLOR = (60, 110, 230)
"""Colour of points published without colours."""
NAME = "/world/points"

Transform = tuple[float, np.ndarray, np.ndarray]
"""``(scale, wxyz, position)`` of a display-frame similarity."""


class PointsLayer:
    """The point cloud node and its "Show 3D points" checkbox (in the current GUI container).

    ``offer`` runs on the bus thread and only stores; ``refresh`` draws (the refresh thread).
    """

    def __init__(self, server: viser.ViserServer) -> None:
        self._scene = server.scene
        self._lock = threading.Lock()
        self._clouds: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self._count = 0
        self._changed = False
        self._generation: int | None = None
        self._transform: Transform | None = None
        self._handle: viser.PointCloudHandle | None = None
        self._bad_logged = False
        self.checkbox = server.gui.add_checkbox("Show 3D points", initial_value=True)

    @property
    def count(self) -> int:
        """Points kept (at most ``MAX_POINTS``)."""
        with self._lock:
            return self._count

    @property
    def visible(self) -> bool:
        """Whether the cloud is drawn now (points kept and the checkbox ticked)."""
        return self._handle is not None and self._handle.visible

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
            self._clouds.append((points, colors))
            self._count += len(points)
            while self._count > MAX_POINTS:
                self._count -= len(self._clouds.popleft()[0])
            self._changed = True

    def clear(self) -> None:
        with self._lock:
            self._clouds.clear()
            self._count = 0
            self._changed = True

    def refresh(self, generation: int, transform: Transform) -> None:
        """Draw what changed; ``generation`` of the estimate's run (a new one clears the points),
        ``transform``: the estimate's display transform, which the points follow."""
        if generation != self._generation:
            if self._generation is not None:
                self.clear()
            self._generation = generation
        with self._lock:
            changed, self._changed = self._changed, False
            clouds = list(self._clouds) if changed else []
        if changed:
            points = np.concatenate([c[0] for c in clouds]) if clouds else np.zeros((0, 3), np.float32)
            colors = np.concatenate([c[1] for c in clouds]) if clouds else np.zeros((0, 3), np.uint8)
            if self._handle is None:
                self._handle = self._scene.add_point_cloud(
                    NAME, points, colors, point_size=POINT_SIZE_M, precision="float32"
                )
                self._transform = None
            else:
                self._handle.points, self._handle.colors = points, colors
        if self._handle is None:
            return
        if self._transform is None or not _same(self._transform, transform):
            self._handle.scale, self._handle.wxyz, self._handle.position = transform
            self._transform = transform
        visible = self.checkbox.value and self._count > 0
        if self._handle.visible != visible:
            self._handle.visible = visible


def _same(a: Transform, b: Transform) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
