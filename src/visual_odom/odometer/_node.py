"""``visual-odom odometer``: the reference monocular odometry as a ROS 2 node (after viso2_ros's
``mono_odometer``).

    visual-odom odometer [--scale ground|unit|gt] [--camera-height M] ... [--ros-args -p NAME:=VALUE ...]

Subscribes ``/visual_odom/image_raw`` (``topics.IMAGE_RAW``, decoded from raw CDR) and
``/visual_odom/camera_info`` (``topics.CAMERA_INFO``, latched); with ``scale:=gt`` also
``/kitti/gt/pose`` (``topics.GT_POSE``, BEST_EFFORT), matched to frames by stamp. Frames that
arrive before the camera info (or before their ground truth, up to ``GT_WAIT_S``) are held, not
dropped, so in lockstep every frame gets its estimate.

Publishes, per frame and stamped with the image's stamp (node ``mono_odometer``):

- ``~/odometry`` (nav_msgs/Odometry): pose of ``base_link_frame_id`` in ``odom_frame_id``; twist
  in ``base_link_frame_id``: the pose change since the previous keyframe over the stamp
  difference (zero on frames without a motion estimate). Covariances are not estimated (zeros).
- ``~/pose`` (geometry_msgs/PoseStamped): the same pose.
- ``~/info`` (diagnostic_msgs/DiagnosticStatus): level OK, or WARN while lost; key/values
  ``got_lost``, ``keyframe_changed``, ``motion_estimate_valid`` (``true``/``false``),
  ``num_matches``, ``num_inliers``, ``runtime_ms`` (the VO's own time), and ``frame`` (odometry
  frame index since the last start) and ``stamp_ns`` (the image's stamp: the message has no header).
- ``/webgui/estimated_pose`` then ``/webgui/estimated_point`` (frame ``world``) and
  ``/webgui/processing_ms``: what a HAL solution publishes, so that ``visual-odom run``'s
  lockstep, recorder and viewer and ``visual-odom eval`` treat the node like one.

Service ``~/reset_pose`` (std_srvs/Trigger, which, unlike Empty, says what it did): the
odometry starts over; the next frame is the origin.

Getting lost is logged once per lost episode (and tracking again once). ``scale:=gt`` without
anyone publishing ground truth (video) falls back to ``unit``, as the HAL reference does.

Frames: poses are of the camera's optical frame (x right, y down, z forward, metres) in the
optical frame of the camera at the first frame, i.e. ``topics.WORLD_FRAME_ID`` until a reset,
a restart of the source (stamps going back), or a change of camera (intrinsics or image size),
after which the camera of that frame is the new origin. No tf lookup or broadcast (tf2_msgs is
not among the project's dependencies; ``~/odometry`` carries the same transform): the pose is
the camera's, so ``odom_frame_id`` defaults to ``world`` and ``base_link_frame_id`` to the
camera's frame (``topics.CAMERA_FRAME_ID``); they only name the frames in ``~/odometry`` and
``~/pose``.

Parameters (read-only; viso2_ros names) and their flags: each parameter ``NAME`` has the flag
``--NAME`` with ``_`` written ``-`` (``camera_height`` <-> ``--camera-height``). Flags are
parameter overrides of the node, so they show up as its ROS parameters; a flag wins over the
same parameter given with ``--ros-args -p``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float32
from std_srvs.srv import Trigger

from ..bus import topics
from ..bus.images import decode_image
from ..bus.messages import pose_message
from ..bus.truth import TruthBuffer
from ..calibration import intrinsics_from_camera_info
from ..errors import VisualOdomError
from ..geometry import rotation_vector
from ..odometry import (
    GroundPlaneScale,
    GroundTruthScale,
    MotionEstimate,
    MotionTracker,
    ScalePolicy,
    TrajectoryEstimator,
    UnitScale,
)
from ..types import CameraIntrinsics, ns_to_stamp
from ._parameters import NODE_NAME, PARAMETERS, settings_from

ODOMETRY = topics.Topic("~/odometry", Odometry, topics.RELIABLE_10)
POSE = topics.Topic("~/pose", PoseStamped, topics.RELIABLE_10)
INFO = topics.Topic("~/info", DiagnosticStatus, topics.RELIABLE_10)
RESET_SERVICE = "~/reset_pose"
"""std_srvs/Trigger: the odometry starts over, the next frame is the origin."""

INFO_KEYS = (
    "got_lost",
    "keyframe_changed",
    "motion_estimate_valid",
    "num_matches",
    "num_inliers",
    "runtime_ms",
    "frame",
    "stamp_ns",
)

GT_WAIT_S = 0.5
"""With ``scale:=gt``, a frame waits this long for its ground truth (it comes on another topic)."""
PENDING_MAX = 30
"""Frames held while no camera info (or ground truth) has come; older ones are dropped."""


class _TruthScale:
    """``GroundTruthScale`` over the ground truth that came: a motion whose frames have none gets
    length 0 (the node warns), rather than an error."""

    def __init__(self) -> None:
        self.positions: dict[int, tuple[float, float, float]] = {}
        """Odometry frame index -> true camera position, filled by the node frame by frame."""
        self._policy = GroundTruthScale(self.positions)
        self.missing = 0

    def scale_m(self, motion: MotionEstimate) -> float:
        if motion.motion_estimate_valid and not (
            motion.frame in self.positions and motion.keyframe in self.positions
        ):
            self.missing += 1
            return 0.0
        return self._policy.scale_m(motion)

    def reset(self) -> None:
        self.positions.clear()


class _Held(NamedTuple):
    """A decoded frame waiting for its camera info or ground truth."""

    stamp_ns: int
    image: np.ndarray
    arrived: float
    """``time.monotonic()`` when it came."""


class _Keyframe(NamedTuple):
    stamp_ns: int
    pose: np.ndarray


class OdometerNode(Node):
    """The reference ``TrajectoryEstimator`` on the image topic; see the module text for its interface.

    Every callback runs in the node's default (mutually exclusive) callback group, and none of
    them blocks, so any executor serves it.
    """

    def __init__(
        self,
        *,
        parameter_overrides: Sequence[Parameter] = (),
        context: Context | None = None,
        node_name: str = NODE_NAME,
    ) -> None:
        """``parameter_overrides`` win over ``--ros-args -p``; a bad value raises
        ``OdometerParameterError``."""
        super().__init__(node_name, context=context, parameter_overrides=list(parameter_overrides))
        values = {}
        for spec in PARAMETERS:
            descriptor = ParameterDescriptor(
                description=spec.description, read_only=True, dynamic_typing=True
            )
            values[spec.name] = self.declare_parameter(spec.name, spec.default, descriptor).value
        self.settings = settings_from(values)

        self._intrinsics: CameraIntrinsics | None = None
        self._odometer: TrajectoryEstimator | None = None
        self._truth_scale: _TruthScale | None = None
        self._pending: deque[_Held] = deque()
        self._truth = TruthBuffer()
        self._shape: tuple[int, ...] | None = None
        self._last_stamp_ns: int | None = None
        self._keyframe: _Keyframe | None = None
        self._frame = 0
        self._lost = False
        self._warned: set[str] = set()

        topics.IMAGE_RAW.subscription(self, self._on_image, raw=True, qos_warnings=True)
        topics.CAMERA_INFO.subscription(self, self._on_camera_info, qos_warnings=True)
        if self.settings.scale == "gt":
            topics.GT_POSE.subscription(self, self._on_truth, qos_warnings=True)
            self.create_timer(0.05, self._drain)  # a frame's wait for its ground truth ends
        self._odometry_pub = ODOMETRY.publisher(self, qos_warnings=True)
        self._pose_pub = POSE.publisher(self, qos_warnings=True)
        self._info_pub = INFO.publisher(self, qos_warnings=True)
        self._estimated_pose_pub = topics.ESTIMATED_POSE.publisher(self, qos_warnings=True)
        self._estimated_point_pub = topics.ESTIMATED_POINT.publisher(self, qos_warnings=True)
        self._processing_pub = topics.PROCESSING_TIME.publisher(self, qos_warnings=True)
        self.create_service(Trigger, RESET_SERVICE, self._on_reset)
        s = self.settings
        self.get_logger().info(
            f"scale {s.scale}, camera height {s.ground.camera_height_m} m, "
            f"pitch {s.ground.camera_pitch_rad} rad; "
            f"waiting for frames on {topics.IMAGE_RAW.name}"
        )

    # --- callbacks: all in the default, mutually exclusive group
    def _on_image(self, raw: bytes) -> None:
        try:
            stamp_ns, image = decode_image(raw)
        except VisualOdomError as err:
            self.get_logger().error(f"skipping a frame: {err}", throttle_duration_sec=10.0)
            return
        if len(self._pending) >= PENDING_MAX:
            self._pending.popleft()
            waiting_for = (
                f"camera info on {topics.CAMERA_INFO.name}"
                if self._intrinsics is None
                else f"ground truth on {topics.GT_POSE.name}"
            )
            self._warn_once("dropping", f"dropping frames: still waiting for {waiting_for}")
        self._pending.append(_Held(stamp_ns, image, time.monotonic()))
        if self._intrinsics is None:
            self._warn_once(
                "no camera info", f"holding frames until camera info comes on {topics.CAMERA_INFO.name}"
            )
        self._drain()

    def _on_camera_info(self, msg: Any) -> None:
        try:
            intrinsics = intrinsics_from_camera_info(msg)
        except VisualOdomError as err:
            self.get_logger().error(f"ignoring camera info: {err}", throttle_duration_sec=10.0)
            return
        if self._intrinsics is not None and intrinsics.matrix.tolist() != self._intrinsics.matrix.tolist():
            self.get_logger().info("camera intrinsics changed: the odometry starts over at the origin")
            self._odometer = None
        self._intrinsics = intrinsics
        self._drain()

    def _on_truth(self, msg: Any) -> None:
        self._truth.add(msg)
        self._drain()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.reset()
        response.success = True
        response.message = "odometry reset: the next frame is the origin"
        self.get_logger().info(response.message)
        return response

    # --- processing
    def reset(self) -> None:
        """Start over: the next frame is frame 0, at the origin."""
        if self._odometer is not None:
            self._odometer.reset()
        self._frame = 0
        self._keyframe = None
        self._lost = False

    def _drain(self) -> None:
        """Process the held frames in order, as far as their camera info and ground truth allow."""
        while self._pending and self._intrinsics is not None:
            held = self._pending[0]
            if not self._truth_ready(held.stamp_ns, held.arrived):
                return
            self._pending.popleft()
            self._process(held.stamp_ns, held.image)

    def _truth_ready(self, stamp_ns: int, arrived: float) -> bool:
        if self.settings.scale != "gt" or (self._odometer is not None and self._truth_scale is None):
            return True  # no ground truth needed (or none was there when the odometry started)
        latest = self._truth.latest_stamp_ns
        if stamp_ns in self._truth or (latest is not None and latest > stamp_ns):
            return True  # it came, or it will not (ground truth comes in stamp order)
        if self._odometer is not None and not self._truth and self.count_publishers(topics.GT_POSE.name) == 0:
            return True  # nobody publishes any (the first frame waits anyway: discovery may lag)
        return time.monotonic() - arrived > GT_WAIT_S

    def _process(self, stamp_ns: int, image: np.ndarray) -> None:
        start = time.perf_counter()
        self._start_over_if_needed(stamp_ns, image.shape)
        odometer = self._odometer or self._new_odometer()
        truth = self._truth.get(stamp_ns)
        if self._truth_scale is not None and truth is not None:
            self._truth_scale.positions[self._frame] = truth
        motion, pose = odometer.process(image)
        self._frame += 1
        twist = self._twist(motion, stamp_ns, pose)
        if motion.keyframe_changed:
            self._keyframe = _Keyframe(stamp_ns, pose)
        self._log_tracking(motion, stamp_ns)
        if self._truth_scale is not None and self._truth_scale.missing:
            self._warn_once(
                "truth missing",
                f"some frames have no ground truth on {topics.GT_POSE.name}: their motions get length 0",
            )
        self._publish(stamp_ns, motion, pose, twist, (time.perf_counter() - start) * 1e3)

    def _start_over_if_needed(self, stamp_ns: int, shape: tuple[int, ...]) -> None:
        """A new sequence (stamps went back) or another camera (image size): start over."""
        reason = None
        if self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns:
            reason = "frame stamps went back (the source restarted)"
        elif self._shape is not None and shape[:2] != self._shape[:2]:
            reason = f"the image size changed to {shape[1]}x{shape[0]}"
        self._last_stamp_ns, self._shape = stamp_ns, shape
        if reason is not None and self._odometer is not None:
            self.get_logger().info(f"{reason}: the odometry starts over at the origin")
            self._odometer = None
        if self._odometer is None:
            self.reset()

    def _new_odometer(self) -> TrajectoryEstimator:
        assert self._intrinsics is not None
        scale: ScalePolicy
        self._truth_scale = None
        name = self.settings.scale
        if name == "gt" and not self._truth and self.count_publishers(topics.GT_POSE.name) == 0:
            self.get_logger().warning(
                f"no ground truth on {topics.GT_POSE.name}: scale gt falls back to unit"
            )
            name = "unit"
        if name == "gt":
            scale = self._truth_scale = _TruthScale()
        elif name == "ground":
            scale = GroundPlaneScale(self.settings.ground)
        else:
            scale = UnitScale()
        self._odometer = TrajectoryEstimator(MotionTracker(self._intrinsics, self.settings.odometry), scale)
        return self._odometer

    def _twist(self, motion: MotionEstimate, stamp_ns: int, pose: np.ndarray) -> Twist:
        """Velocity of the camera in its own frame: the pose change since the keyframe over the
        stamp difference; zero without a motion estimate."""
        twist = Twist()
        keyframe = self._keyframe
        if not motion.motion_estimate_valid or keyframe is None or stamp_ns <= keyframe.stamp_ns:
            return twist
        dt = (stamp_ns - keyframe.stamp_ns) / 1e9
        delta = np.linalg.inv(keyframe.pose) @ pose
        linear = delta[:3, 3] / dt
        angular = rotation_vector(delta[:3, :3]) / dt
        twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in linear)
        twist.angular.x, twist.angular.y, twist.angular.z = (float(v) for v in angular)
        return twist

    def _log_tracking(self, motion: MotionEstimate, stamp_ns: int) -> None:
        """Once per lost episode, not once per frame."""
        if motion.got_lost and not self._lost:
            self.get_logger().warning(
                f"lost track at frame {motion.frame} (stamp {stamp_ns / 1e9:.3f} s): "
                f"{motion.num_matches} tracks, "
                f"{motion.num_inliers} inliers; restarting from there"
            )
        elif self._lost and not motion.got_lost:
            self.get_logger().info(f"tracking again at frame {motion.frame} (stamp {stamp_ns / 1e9:.3f} s)")
        self._lost = motion.got_lost

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(message)

    def _publish(
        self, stamp_ns: int, motion: MotionEstimate, pose: np.ndarray, twist: Twist, processing_ms: float
    ) -> None:
        sec, nanosec = ns_to_stamp(stamp_ns)
        stamp = Time(sec=sec, nanosec=nanosec)
        pose_msg = pose_message(pose)
        s = self.settings

        odometry = Odometry()
        odometry.header.stamp, odometry.header.frame_id = stamp, s.odom_frame_id
        odometry.child_frame_id = s.base_link_frame_id
        odometry.pose.pose = pose_msg
        odometry.twist.twist = twist
        self._odometry_pub.publish(odometry)

        stamped = PoseStamped()
        stamped.header.stamp, stamped.header.frame_id = stamp, s.odom_frame_id
        stamped.pose = pose_msg
        self._pose_pub.publish(stamped)
        self._info_pub.publish(self._info(motion, stamp_ns))

        # As the HAL does: orientation first, then the point that pairs and paces the frame.
        estimate = PoseStamped()
        estimate.header.stamp, estimate.header.frame_id = stamp, topics.WORLD_FRAME_ID
        estimate.pose = pose_msg
        self._estimated_pose_pub.publish(estimate)
        self._processing_pub.publish(Float32(data=float(processing_ms)))
        point = topics.ESTIMATED_POINT.msg_type()
        point.header = estimate.header
        point.point.x, point.point.y, point.point.z = (
            pose_msg.position.x,
            pose_msg.position.y,
            pose_msg.position.z,
        )
        self._estimated_point_pub.publish(point)

    def _info(self, motion: MotionEstimate, stamp_ns: int) -> DiagnosticStatus:
        status = DiagnosticStatus()
        status.name = f"{self.get_name()}: visual odometry"
        status.hardware_id = self.settings.base_link_frame_id
        if motion.got_lost:
            status.level = DiagnosticStatus.WARN
            status.message = "lost: too few tracks or inliers; restarting from this frame"
        else:
            status.level = DiagnosticStatus.OK
            status.message = (
                "motion estimated"
                if motion.motion_estimate_valid
                else "no motion estimate (too little parallax)"
            )
        values = {
            "got_lost": _flag(motion.got_lost),
            "keyframe_changed": _flag(motion.keyframe_changed),
            "motion_estimate_valid": _flag(motion.motion_estimate_valid),
            "num_matches": str(motion.num_matches),
            "num_inliers": str(motion.num_inliers),
            "runtime_ms": f"{motion.runtime_ms:.3f}",
            "frame": str(motion.frame),
            "stamp_ns": str(stamp_ns),
        }
        status.values = [KeyValue(key=key, value=values[key]) for key in INFO_KEYS]
        return status


def _flag(value: bool) -> str:
    return "true" if value else "false"
