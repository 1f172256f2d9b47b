from __future__ import annotations

import math
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo

from visual_odom.bagtools._typestore import TYPESTORE
from visual_odom.calibration import (
    KITTI_EXERCISE_INTRINSICS,
    estimate_intrinsics,
    intrinsics_from_camera_info,
    load_calibration,
)
from visual_odom.errors import CalibrationError

CAMERA_CALIBRATION_YAML = """\
image_width: 640
image_height: 480
camera_name: webcam
camera_matrix:
  rows: 3
  cols: 3
  data: [500.5, 0, 320.25, 0, 501.5, 240.75, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.1, -0.2, 0, 0, 0]
"""

CAMERA_INFO_DUMP_YAML = """\
header:
  frame_id: cam
height: 480
width: 640
distortion_model: plumb_bob
k: [500.5, 0.0, 320.25, 0.0, 501.5, 240.75, 0.0, 0.0, 1.0]
"""

WEBCAM = (500.5, 501.5, 320.25, 240.75, 640, 480)


def test_kitti_calib_txt(kitti_dir: Path) -> None:
    intrinsics = load_calibration(kitti_dir / "calib.txt")
    assert intrinsics == KITTI_EXERCISE_INTRINSICS._replace(width=0, height=0)  # size unknown


@pytest.mark.parametrize(
    "text",
    [CAMERA_CALIBRATION_YAML, CAMERA_INFO_DUMP_YAML],
    ids=["camera_calibration", "camera_info_dump"],
)
def test_camera_info_yaml(tmp_path: Path, text: str) -> None:
    path = tmp_path / "camera.yaml"
    path.write_text(text)
    assert tuple(load_calibration(path)) == WEBCAM


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param("P0: 1 2 3\n", "needs 12 numbers", id="short-p0"),
        pytest.param("P1: 1 0 0 0 0 1 0 0 0 0 1 0\n", "neither a KITTI calib.txt", id="no-p0"),
        pytest.param("just: [a, yaml, file]\n", "neither a KITTI calib.txt", id="other-yaml"),
        pytest.param("{{{ not yaml", "neither a KITTI calib.txt", id="not-yaml"),
        pytest.param("k: [0, 0, 0, 0, 0, 0, 0, 0, 0]\n", "not a calibrated 3x3 K", id="zero-k"),
        pytest.param("k: [1, 0, 0, 0, 1, 0, 0, 0]\n", "not a calibrated 3x3 K", id="eight-numbers"),
        pytest.param("k: [1, 0, 0, 0, 1, 0, 0, 0, 1]\nwidth: wide\n", "not numeric", id="bad-width"),
    ],
)
def test_bad_calibration_files(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "calib.txt"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=match) as info:
        load_calibration(path)
    assert "\n" not in str(info.value)


def test_missing_calibration_file(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="cannot read calibration file"):
        load_calibration(tmp_path / "nope.yaml")


def test_from_rclpy_and_rosbags_camera_info() -> None:
    rclpy_msg = CameraInfo(width=640, height=480, k=[500.5, 0, 320.25, 0, 501.5, 240.75, 0, 0, 1])
    rosbags_msg = TYPESTORE.deserialize_cdr(serialize_message(rclpy_msg), "sensor_msgs/msg/CameraInfo")
    assert tuple(intrinsics_from_camera_info(rclpy_msg)) == WEBCAM
    assert tuple(intrinsics_from_camera_info(rosbags_msg)) == WEBCAM


def test_uncalibrated_camera_info_is_an_error() -> None:
    with pytest.raises(CalibrationError, match="not a calibrated 3x3 K"):
        intrinsics_from_camera_info(CameraInfo(width=640, height=480))
    with pytest.raises(CalibrationError, match="no camera matrix"):
        intrinsics_from_camera_info(object())


def test_estimate_intrinsics() -> None:
    intrinsics = estimate_intrinsics(688, 550)
    assert intrinsics.fx == intrinsics.fy == pytest.approx(688 / (2 * math.tan(math.radians(30))))
    assert (intrinsics.cx, intrinsics.cy, intrinsics.width, intrinsics.height) == (
        343.5,
        274.5,
        688,
        550,
    )
    with pytest.raises(CalibrationError, match="no frame size"):
        estimate_intrinsics(0, 480)
