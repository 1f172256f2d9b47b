"""The node's parameters (viso2_ros names), their checks and their command-line flags."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import rclpy.utilities
from rclpy.parameter import Parameter

from ..bus import topics
from ..errors import OdometerParameterError, VisualOdomError
from ..odometry import DETECTOR_NAMES, SCALE_NAMES, GroundPlaneParams, OdometryParams, ScaleName

NODE_NAME = "mono_odometer"
PROG = "visual-odom odometer"


class _Spec(NamedTuple):
    name: str
    default: Any
    description: str
    minimum: float | None = None
    """Values must be greater than this (None: any value of the type)."""


_DEFAULT_ODOMETRY = OdometryParams()
PARAMETERS = (
    _Spec(
        "scale",
        "ground",
        "where metres come from: ground (camera height over the road plane), "
        "unit (every motion 1), gt (ground truth on /kitti/gt/pose; unit if there is none)",
    ),
    _Spec("camera_height", 1.65, "height of the camera above the road, metres (KITTI: 1.65)", 0.0),
    _Spec("camera_pitch", 0.0, "downward tilt of the optical axis from the road plane, radians"),
    _Spec("detector", _DEFAULT_ODOMETRY.detector, f"corner detector: {' or '.join(DETECTOR_NAMES)}"),
    _Spec("max_features", _DEFAULT_ODOMETRY.max_features, "number of tracks to keep alive", 0),
    _Spec("bucket_width", _DEFAULT_ODOMETRY.bucket_width, "bucketing cell width, pixels", 0),
    _Spec("bucket_height", _DEFAULT_ODOMETRY.bucket_height, "bucketing cell height, pixels", 0),
    _Spec("ransac_iters", _DEFAULT_ODOMETRY.ransac_iters, "essential-matrix RANSAC iterations", 0),
    _Spec("inlier_threshold", _DEFAULT_ODOMETRY.inlier_threshold, "RANSAC inlier distance, pixels", 0.0),
    _Spec(
        "motion_threshold",
        _DEFAULT_ODOMETRY.motion_threshold,
        "a frame is integrated once the median track moved this far since the keyframe, pixels",
        0.0,
    ),
    _Spec(
        "odom_frame_id",
        topics.WORLD_FRAME_ID,
        "frame_id of ~/odometry and ~/pose: the optical "
        "frame of the camera at the first frame (or the last reset)",
    ),
    _Spec(
        "base_link_frame_id",
        topics.CAMERA_FRAME_ID,
        "child_frame_id of ~/odometry: the camera's optical frame, whose pose and twist it carries",
    ),
)
"""The node's parameters with their defaults; the flag of ``name`` is ``--name-with-dashes``."""


def flag_of(name: str) -> str:
    """The command-line flag of a parameter: ``camera_height`` -> ``--camera-height``."""
    return "--" + name.replace("_", "-")


@dataclass(frozen=True)
class OdometerSettings:
    """The node's parameters, checked and grouped by the piece they configure."""

    odometry: OdometryParams
    ground: GroundPlaneParams
    scale: ScaleName
    odom_frame_id: str
    base_link_frame_id: str


def settings_from(values: dict[str, Any]) -> OdometerSettings:
    """Check parameter values (name -> value, every ``PARAMETERS`` name) and group them.

    Integers are accepted for decimal parameters (``-p camera_height:=2``)."""
    checked: dict[str, Any] = {}
    for spec in PARAMETERS:
        value = values[spec.name]
        checked[spec.name] = _checked(spec, value)
    for name, names in (("scale", SCALE_NAMES), ("detector", DETECTOR_NAMES)):
        if checked[name] not in names:
            raise OdometerParameterError(_bad(name, checked[name], f"one of {', '.join(names)}"))
    for name in ("odom_frame_id", "base_link_frame_id"):
        if not checked[name]:
            raise OdometerParameterError(_bad(name, "", "a non-empty frame id"))
    if checked["odom_frame_id"] == checked["base_link_frame_id"]:
        raise OdometerParameterError(
            f"parameters odom_frame_id and base_link_frame_id are both {checked['odom_frame_id']!r}; "
            "give the child frame another name"
        )
    if abs(checked["camera_pitch"]) >= math.pi / 2:
        pitch = checked["camera_pitch"]
        raise OdometerParameterError(_bad("camera_pitch", pitch, "an angle within ±π/2 (radians)"))
    odometry_fields = (
        "detector", "max_features", "bucket_width", "bucket_height",
        "ransac_iters", "inlier_threshold", "motion_threshold",
    )  # fmt: skip
    try:
        odometry = OdometryParams(**{name: checked[name] for name in odometry_fields})
        ground = GroundPlaneParams(checked["camera_height"], camera_pitch_rad=checked["camera_pitch"])
    except VisualOdomError as err:  # cross-field checks of the library
        raise OdometerParameterError(f"odometer parameters: {err}") from err
    frames = checked["odom_frame_id"], checked["base_link_frame_id"]
    return OdometerSettings(odometry, ground, checked["scale"], *frames)


def _checked(spec: _Spec, value: Any) -> Any:
    kind = type(spec.default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not kind:
        expected = {float: "a number", int: "an integer", str: "a string"}[kind]
        raise OdometerParameterError(_bad(spec.name, value, expected))
    if kind is float and not math.isfinite(value):
        raise OdometerParameterError(_bad(spec.name, value, "a finite number"))
    if spec.minimum is not None and not value > spec.minimum:
        raise OdometerParameterError(_bad(spec.name, value, "positive"))
    return value


def _bad(name: str, value: object, expected: str) -> str:
    return (
        f"parameter {name} must be {expected}, not {value!r}; "
        f"set it with {flag_of(name)} VALUE or --ros-args -p {name}:=VALUE"
    )


# --- command line
class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise OdometerParameterError(f"{message}; see {PROG} --help")


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog=PROG,
        description="The reference monocular visual odometry as a ROS 2 node (like viso2_ros mono_odometer).",
        epilog=(
            "Every flag sets the ROS parameter of the same name with _ for - (--camera-height is "
            "camera_height); parameters can also be given as --ros-args -p camera_height:=1.65, and "
            "a flag wins over the same -p. Topics: ~/odometry, ~/pose, ~/info, /webgui/estimated_point "
            "and /webgui/estimated_pose; service ~/reset_pose (std_srvs/Trigger). Node name: "
            f"{NODE_NAME} (--ros-args -r __node:=NAME to rename)."
        ),
    )
    for spec in PARAMETERS:
        kind = type(spec.default)
        choices = {"scale": SCALE_NAMES, "detector": DETECTOR_NAMES}.get(spec.name)
        parser.add_argument(
            flag_of(spec.name),
            dest=spec.name,
            type=kind,
            choices=choices,
            default=None,
            metavar=None if choices else spec.name.upper(),
            help=f"{spec.description} (default {spec.default})",
        )
    return parser


def parameter_overrides_from(argv: Sequence[str]) -> list[Parameter]:
    """The parameters the flags among ``argv`` set (ROS arguments are left to rclpy)."""
    try:
        plain = rclpy.utilities.remove_ros_args([PROG, *argv])[1:]
    except RuntimeError as err:  # rclpy's RCLInvalidROSArgsError
        raise OdometerParameterError(f"bad --ros-args: {str(err).split(', at ')[0]}") from err
    args = build_parser().parse_args(plain)
    parameter: Callable[..., Parameter] = Parameter  # rclpy's constructor has no annotations
    return [parameter(name, value=value) for name, value in vars(args).items() if value is not None]
