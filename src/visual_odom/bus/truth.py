"""Ground truth looked up by frame stamp: it comes on its own topic, beside the frames."""

from __future__ import annotations

from collections import OrderedDict

from ..types import StampedPose
from .messages import pose_to_stamped

KEPT = 2000
"""Positions kept: far more than frames in flight, far less than memory would notice."""


class TruthBuffer:
    """The newest ground-truth positions by stamp (not thread-safe: callers hold their lock)."""

    def __init__(self, kept: int = KEPT) -> None:
        self._positions: OrderedDict[int, tuple[float, float, float]] = OrderedDict()
        self._kept = kept
        self.latest_stamp_ns: int | None = None
        """The stamp of the last pose to come, not the largest: a restarted bag goes back."""

    def add(self, msg: object) -> StampedPose:
        """Keep a PoseStamped's position (rclpy or rosbags message) under its stamp."""
        truth = pose_to_stamped(msg)
        self._positions[truth.stamp_ns] = truth.xyz
        while len(self._positions) > self._kept:
            self._positions.popitem(last=False)
        self.latest_stamp_ns = truth.stamp_ns
        return truth

    def get(self, stamp_ns: int) -> tuple[float, float, float] | None:
        return self._positions.get(stamp_ns)

    def __contains__(self, stamp_ns: int) -> bool:
        return stamp_ns in self._positions

    def __len__(self) -> int:
        return len(self._positions)
