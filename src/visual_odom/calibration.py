"""Camera intrinsics from calibration files, CameraInfo messages, or an estimate.

Intrinsics are pixels in the camera optical frame (x right, y down, z forward);
``width``/``height`` 0 means the source does not say (a KITTI calib.txt).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .errors import CalibrationError
from .types import CameraIntrinsics

KITTI_EXERCISE_INTRINSICS = CameraIntrinsics(
    fx=718.856, fy=718.856, cx=607.1928, cy=185.2157, width=1241, height=376
)
"""The matrix the exercise text prescribes: P0 of KITTI odometry sequences 00–02."""

ESTIMATED_HFOV_DEG = 60.0
"""Horizontal field of view assumed by ``estimate_intrinsics``."""


def _from_matrix(k: ArrayLike, width: object, height: object, source: str) -> CameraIntrinsics:
    """Intrinsics from a row-major 3×3 camera matrix; an all-zero K (uncalibrated) is an error."""
    try:
        values = np.asarray(k, dtype=np.float64).reshape(-1)
        size = (int(width), int(height))  # type: ignore[call-overload]
    except (TypeError, ValueError) as err:
        raise CalibrationError(
            f"{source}: the camera matrix or image size is not numeric ({err}); fix the file"
        ) from err
    if values.size != 9 or not np.all(np.isfinite(values)) or values[0] <= 0 or values[4] <= 0:
        raise CalibrationError(
            f"{source}: the camera matrix {values.tolist()} is not a calibrated 3x3 K "
            "(fx and fy must be positive); calibrate the camera or pass its calibration file"
        )
    return CameraIntrinsics(
        fx=float(values[0]),
        fy=float(values[4]),
        cx=float(values[2]),
        cy=float(values[5]),
        width=size[0],
        height=size[1],
    )


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise CalibrationError(f"cannot read calibration file {path}: {err}; check the path") from err


def _parse_p0(text: str, path: Path) -> np.ndarray:
    for line in text.splitlines():
        if line.startswith("P0:"):
            try:
                return np.array(line[3:].split(), dtype=np.float64).reshape(3, 4)
            except ValueError as err:
                raise CalibrationError(
                    f"{path}: the P0 line needs 12 numbers ({err}); restore calib.txt from KITTI"
                ) from err
    raise CalibrationError(f"{path} has no 'P0:' line; use the calib.txt of the KITTI sequence")


def read_kitti_projection(path: str | Path) -> np.ndarray:
    """The 3×4 projection matrix on the ``P0:`` line of a KITTI calib.txt (left gray camera)."""
    path = Path(path)
    return _parse_p0(_read_text(path), path)


def load_calibration(path: str | Path) -> CameraIntrinsics:
    """Intrinsics from a KITTI calib.txt (its ``P0:`` line) or a ROS camera_info YAML.

    The YAML may be ``camera_calibration``'s file (``camera_matrix.data``, ``image_width``,
    ``image_height``) or a CameraInfo dump (``k``/``K``, ``width``, ``height``).
    """
    path = Path(path)
    text = _read_text(path)
    if any(line.startswith("P0:") for line in text.splitlines()):
        return _from_matrix(_parse_p0(text, path)[:, :3], 0, 0, str(path))
    # Imported here: every HAL process imports this module, few read a YAML (12 ms at each start).
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        doc = YAML(typ="safe").load(text)
    except YAMLError:
        doc = None
    if isinstance(doc, dict):
        matrix = doc.get("camera_matrix")
        k = matrix.get("data") if isinstance(matrix, dict) else doc.get("k", doc.get("K"))
        if isinstance(k, list):
            width = doc.get("image_width", doc.get("width", 0))
            height = doc.get("image_height", doc.get("height", 0))
            return _from_matrix(k, width, height, str(path))
    raise CalibrationError(
        f"{path} is neither a KITTI calib.txt (no 'P0:' line) nor a camera_info YAML "
        "(no camera_matrix.data or K); pass one of those"
    )


def intrinsics_from_camera_info(msg: object) -> CameraIntrinsics:
    """Intrinsics from a ``sensor_msgs/CameraInfo`` (rclpy or rosbags object; ``k`` or ROS 1 ``K``)."""
    k = getattr(msg, "k", None)
    if k is None:
        k = getattr(msg, "K", None)
    if k is None:
        raise CalibrationError(
            f"{type(msg).__name__} has no camera matrix k; pass a sensor_msgs/CameraInfo message"
        )
    return _from_matrix(k, getattr(msg, "width", 0), getattr(msg, "height", 0), "camera_info")


def estimate_intrinsics(width: int, height: int) -> CameraIntrinsics:
    """A stand-in for the intrinsics of an uncalibrated video: square pixels, no distortion,
    principal point at the image centre, f = width / (2 tan(HFOV/2)) with HFOV = 60°.

    Monocular VO needs some K to compute the essential matrix. 60° is close to the horizontal
    field of view of common webcams and phone cameras in video mode (KITTI's is 82°); a moderate
    error in f biases the recovered rotation angles and heading but keeps tracking and pose
    recovery working, which is what an uncalibrated demo needs.
    The centre is ((width - 1) / 2, (height - 1) / 2), OpenCV's pixel-centre convention.
    """
    if width <= 0 or height <= 0:
        raise CalibrationError(
            f"cannot estimate intrinsics for a {width}x{height} image; the source reports no frame size"
        )
    f = width / (2.0 * math.tan(math.radians(ESTIMATED_HFOV_DEG) / 2.0))
    return CameraIntrinsics(
        fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=width, height=height
    )
