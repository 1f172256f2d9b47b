"""The exercise's WebGUI module: ``import WebGUI`` (initialises rclpy, as the exercise promises).

Coordinates: camera 0's optical frame at frame 0 (x right, y down, z forward, metres).
To skip a frame already processed: compare ``WebGUI.getFrameIndex()`` with the last one you used.
"""

from collections.abc import Sequence as _Sequence

import numpy as _np

from visual_odom import hal as _hal

_hal.init_rclpy()


def getImage() -> "_np.ndarray | None":
    """The newest frame as an H×W×3 BGR uint8 array you may modify; None before the first."""
    return _hal.client().get_image()


def getFrameIndex() -> int:
    """The source's number of the frame getImage() last returned: 0, 1, 2, … within the current
    pass of the bag or video (0 again after a rewind or a loop); -1 before any.

    The loop runs faster (50 Hz) than frames arrive (10 Hz): the same index means the same frame.
    A jump of more than one means your loop missed frames (it was busy): see Lockstep."""
    return _hal.client().frame_index()


def getImageStamp() -> "float | None":
    """Header stamp, in seconds, of the frame getImage() last returned."""
    return _hal.client().frame_stamp()


def getGT() -> "list[float] | None":
    """[x, y, z] ground truth of the frame getImage() last returned; None without ground truth."""
    return _hal.client().get_ground_truth()


def getCameraMatrix() -> "_np.ndarray":
    """The 3×3 camera matrix K of the input frames."""
    return _hal.client().camera_matrix()


def showImage(image: "_np.ndarray") -> None:
    """Show a gray or BGR uint8 (or float in [0, 1]) image as the debug image."""
    _hal.client().show_image(image)


def showEstimatedPoint(point: "_Sequence[float]") -> None:
    """Publish your estimate [x, y, z] for the frame getImage() last returned."""
    _hal.client().show_estimated_point(point)


def showEstimatedPose(pose: "_np.ndarray") -> None:
    """Publish your estimate as a 4×4 (or 3×4) [R|t] for the frame getImage() last returned:
    the camera's pose in camera 0's frame. Its position counts as showEstimatedPoint; its
    orientation lets the evaluation report rotation errors too (an addition to the exercise API)."""
    _hal.client().show_estimated_pose(pose)


def showPoints(points: "_np.ndarray", colors: "_np.ndarray | None" = None) -> None:
    """Show 3D points (N×3, camera 0's frame like your estimates, metres) in the viewer, with
    optional N×3 RGB 0-255 colours; the viewer keeps the newest ones (an addition to the
    exercise API)."""
    _hal.client().show_points(points, colors)
