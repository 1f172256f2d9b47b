"""The exercise's web viewer (viser): images, trajectories, errors, and the runtime's controls.

``Viewer(node, controls)`` subscribes on the runtime's node and serves the page; see
``_world`` for the display frame and ``_viewer`` for when trajectories restart.
"""

from ._viewer import PageState, Viewer

__all__ = ["PageState", "Viewer"]
