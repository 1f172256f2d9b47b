"""The one front that turns what the user gave into a source."""

from __future__ import annotations

from pathlib import Path

from rclpy.node import Node

from ..errors import VisualOdomError
from ._base import FrameSource


def open_source(
    *,
    bag: str | Path | None = None,
    video: str | Path | None = None,
    live: bool = False,
    node: Node | None = None,
    fps: float | None = None,
    start_s: float = 0.0,
    max_frames: int | None = None,
) -> FrameSource:
    """Open exactly one of a bag, a video file or the live topics (which need a node).

    ``max_frames`` ends a bag after that many frames (and what was recorded with them)."""
    if sum((bag is not None, video is not None, live)) != 1:
        raise VisualOdomError("give exactly one input: --bag BAG, --video FILE or --live")
    if bag is not None:
        from .bag import BagSource

        return BagSource(bag, start_s=start_s, max_frames=max_frames)
    if video is not None:
        from .video import VideoSource

        return VideoSource(video, fps=fps)
    if node is None:
        raise VisualOdomError("live input needs the runtime's node")
    from .live import LiveSource

    return LiveSource(node)
