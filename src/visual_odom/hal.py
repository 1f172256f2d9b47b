"""The exercise's HAL (``WebGUI``, ``Frequency``): a thin client of the runtime's ROS 2 topics.

It reads and writes exactly the topics a ROS 2-direct node would use (``visual_odom.topics``);
there is no second path. Its node lives in a private rclpy context, spun on a background thread,
so student code that calls ``rclpy.init()``/``rclpy.shutdown()`` itself does not disturb it.
"""

from __future__ import annotations

import atexit
import math
import os
import sys
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Sequence

import cv2
import numpy as np
import rclpy
import rclpy.utilities
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.subscription import Subscription
from std_msgs.msg import Float32

from .bus import topics
from .bus.dds import configure_middleware
from .bus.images import decode_image, encode_image, fit_width
from .bus.messages import pose_message
from .bus.points import as_points, encode_cloud
from .bus.truth import TruthBuffer
from .calibration import intrinsics_from_camera_info
from .errors import HalError
from .types import ns_to_stamp

_GT_WAIT_S = 0.2
_CAMERA_INFO_WAIT_S = 5.0
_CAMERA_INFO_RUNTIME_WAIT_S = 30.0
"""Longer, when the runtime's camera_info writer is in the graph: it is coming."""
_POLL_WAIT_S = 0.001
_DELIVERY_WAIT_S = 2.0
_FRAME_NUMBERS_KEPT = 2000
_MATCH_WAIT_S = 5.0

HAL_NODE_NAME = "webgui_hal"
HAL_READS = frozenset(t.name for t in (topics.IMAGE_RAW, topics.GT_POSE, topics.CAMERA_INFO))
"""Topics that every HAL (this one, and C++'s in ``cpp/support/hal.cpp``) reads: the runtime
holds frame 0 until it has matched the new HAL's reader on each."""

stopped_by_runtime = False
"""Set by the student process's SIGTERM handler (``runtime/student_main.py``): nothing to deliver."""

RUNTIME_TOPICS_ENV = "VISUAL_ODOM_RUNTIME_TOPICS"
"""Set by the runtime for the student process it starts to the topics it writes, comma-separated:
the HAL's readers match those before its writers exist, so the runtime, seeing the estimate
writer, knows the student can take frame 0 (in every mode: started with a fixed 1 s settle
instead, a restarted student on 2 loaded cores missed frames 0 and 1)."""
LOCKSTEP_ENV = "VISUAL_ODOM_LOCKSTEP"
"""Set (to 1) by the runtime for a student process it paces in lockstep (``eval``, ``grade``,
``run --lockstep``): ``Frequency.tick`` ends its sleep as soon as the next frame is there."""
FRAMES_AHEAD_ENV = "VISUAL_ODOM_FRAMES_AHEAD"
"""Set by the runtime for a student in lockstep that it may send that many frames ahead of the one
being worked on (``eval``, ``grade``): the HAL hands them out as lockstep without frames ahead
would, so the next one is there as soon as its estimate has gone out (see ``_next_frame``)."""
SHOWN_PIXELS = 1920 * 1080
"""``showImage`` scales images down to ``topics.DEBUG_IMAGE_WIDTH`` wide and, a tall one, to
this many pixels before they go on the bus: 8000×8000 debug frames took the runtime to 1.67 GB."""


class _SharedDefaultContext(Context):
    """rclpy's default context as ``import WebGUI`` leaves it: initialised, as the exercise text
    promises, and tolerant of the student's own ``rclpy.init()`` that a ROS 2-direct script makes
    after the import (plain rclpy would raise "must only be called once")."""

    def init(self, args=None, *, initialize_logging=True, domain_id=None):  # type: ignore[no-untyped-def]
        if not self.ok():
            super().init(args, initialize_logging=initialize_logging, domain_id=domain_id)


def init_rclpy() -> None:
    """Initialise rclpy's default context once, the way importing WebGUI promises."""
    configure_middleware()
    if rclpy.utilities.g_default_context is None:
        # rclpy annotates its lazily made default context as always None.
        rclpy.utilities.g_default_context = _SharedDefaultContext()  # type: ignore[assignment]
    if not rclpy.utilities.ok():
        rclpy.init()


class HalClient:
    """The state behind the HAL functions: the frames received (the newest is returned, or with
    ``FRAMES_AHEAD_ENV`` each in order), ground truth by stamp, intrinsics."""

    def __init__(self) -> None:
        """After ``init_rclpy`` (importing the HAL), which configured the middleware."""
        self._context = Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node(HAL_NODE_NAME, context=self._context, start_parameter_services=False)
        self._lock = threading.Condition()
        self._frames_ahead = int(os.environ.get(FRAMES_AHEAD_ENV) or 0)
        self._raw_frames: deque[tuple[int, bytes]] = deque(maxlen=self._frames_ahead + 2)
        """(index, message) of the newest frames received, the first one received being index 0:
        the one returned last and those sent ahead of it."""
        self._received = 0
        self._returned_index = -1
        self._answered_index = -1
        """The index of the frame returned last when an estimate last went out."""
        self._went_on: set[int] = set()
        """Stamps of this pass's frames that lockstep went on without (``topics.WENT_ON``)."""
        self._returned_stamp_ns: int | None = None
        self._ground_truth = TruthBuffer()
        self._frame_numbers: OrderedDict[int, int] = OrderedDict()
        """The source's number of each frame, by stamp (the runtime sends it before the frame)."""
        self._camera_matrix: np.ndarray | None = None
        node = self._node
        self._numbers_sub = topics.FRAME_NUMBER.subscription(node, self._on_frame_number)
        self._truth_sub = topics.GT_POSE.subscription(node, self._on_pose)
        inputs = [
            self._numbers_sub,
            topics.IMAGE_RAW.subscription(node, self._on_image, raw=True),
            self._truth_sub,
            topics.CAMERA_INFO.subscription(node, self._on_camera_info),
        ]
        assert {s.topic_name for s in inputs} >= HAL_READS  # what the runtime waits for
        written = {name for name in os.environ.get(RUNTIME_TOPICS_ENV, "").split(",") if name}
        if written:
            self._wait_for_inputs_matched([s for s in inputs if s.topic_name in written])
        self._point_pub = topics.ESTIMATED_POINT.publisher(node)
        self._pose_pub = topics.ESTIMATED_POSE.publisher(node)
        self._debug_pub = topics.IMAGE_DEBUG.publisher(node)
        self._points_pub = topics.POINTS.publisher(node)
        self._rate_pub = topics.LOOP_RATE.publisher(node)
        self._rate_published_at = -math.inf
        self._processing_pub = topics.PROCESSING_TIME.publisher(node)
        self._returned_at: float | None = None
        """``time.perf_counter()`` when getImage() returned a new frame; cleared by its estimate."""
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(node)
        self._spin_thread = threading.Thread(target=self._spin, name="webgui-hal", daemon=True)
        self._spin_thread.start()
        atexit.register(self.close)

    def _wait_for_inputs_matched(self, inputs: list[Subscription]) -> None:
        """The student's half of a handshake: our readers of the topics the runtime writes match its
        writers before our writers exist; the runtime sends the first frame once it matched our
        estimate writer. A BEST_EFFORT reader that has not matched yet drops what comes: without
        this, 6 of 8 evals lost frame 0's ground truth (and fell back to unit scale) when the
        runtime did not wait out a 1 s settle; going by what the graph showed, 1 in 8 still did
        on a loaded machine, hence the runtime's list of its topics."""
        deadline = time.monotonic() + _MATCH_WAIT_S
        while time.monotonic() < deadline:
            if all(s.get_publisher_count() >= 1 for s in inputs):
                return
            time.sleep(0.005)  # rclpy offers no event for a matched publisher

    def close(self) -> None:
        """Deliver what was published, then stop spinning before the interpreter tears rclpy
        down under the spinning thread. A student file that ends right after its last
        estimate must not lose it."""
        try:
            estimates = (self._point_pub, self._pose_pub, self._processing_pub)
            for publisher in () if stopped_by_runtime else estimates:
                publisher.wait_for_all_acked(Duration(seconds=_DELIVERY_WAIT_S))
        except RCLError:  # a signal (Ctrl-C, SIGTERM) shut the context down: nothing to deliver
            pass
        self._executor.shutdown(timeout_sec=1.0)
        self._spin_thread.join(timeout=1.0)  # it checks the context once more on its way out
        self._node.destroy_node()
        for context in (self._context, rclpy.utilities.get_default_context()):
            context.try_shutdown()
            context.destroy()  # frees the DDS participant and its shared-memory segment

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except (ExternalShutdownException, RCLError):  # context shut down at interpreter exit
            pass

    # --- bus callbacks: store, never compute
    def _on_image(self, raw: bytes) -> None:
        with self._lock:
            self._raw_frames.append((self._received, raw))
            self._received += 1
            self._lock.notify_all()

    def _on_frame_number(self, msg: object) -> None:
        stamp_ns, number, *went_on = msg.data  # type: ignore[attr-defined]
        with self._lock:
            if went_on == [topics.WENT_ON]:
                self._went_on.add(int(stamp_ns))
                self._lock.notify_all()
                return
            if number == 0:  # a new pass: its stamps may be the last one's
                self._went_on.clear()
            self._frame_numbers[int(stamp_ns)] = int(number)
            self._frame_numbers.move_to_end(int(stamp_ns))
            while len(self._frame_numbers) > _FRAME_NUMBERS_KEPT:
                self._frame_numbers.popitem(last=False)
            self._lock.notify_all()

    def _on_pose(self, msg: object) -> None:
        with self._lock:
            self._ground_truth.add(msg)
            self._lock.notify_all()

    def _on_camera_info(self, msg: object) -> None:
        with self._lock:
            self._camera_matrix = intrinsics_from_camera_info(msg).matrix
            self._lock.notify_all()

    # --- the HAL
    def get_image(self) -> np.ndarray | None:
        with self._lock:
            # Nothing new yet: wait a moment for it. A loop polling getImage() then leaves the
            # GIL to the bus thread instead of starving it (Python hands the GIL over only
            # every 5 ms), which is what delivers the next frame.
            self._lock.wait_for(self._has_next_frame, timeout=_POLL_WAIT_S)
            if not self._raw_frames:
                return None
            index, raw = self._next_frame()
        stamp_ns, image = decode_image(raw)
        with self._lock:
            if index != self._returned_index:
                self._returned_at = time.perf_counter()
            self._returned_index, self._returned_stamp_ns = index, stamp_ns
        return image

    def wait_for_new_frame(self, timeout_s: float) -> None:
        """Until a frame arrives that getImage() has not returned yet, or ``timeout_s``."""
        with self._lock:
            self._lock.wait_for(self._has_next_frame, timeout=timeout_s)

    def _has_next_frame(self) -> bool:
        """getImage() would return a frame it has not returned yet (under ``_lock``)."""
        return self._next_frame()[0] != self._returned_index if self._raw_frames else False

    def _next_frame(self) -> tuple[int, bytes]:
        """(index, message) of the frame getImage() returns now (under ``_lock``; one received).

        The newest, unless the runtime may send frames ahead: then the one after the frame
        returned last once that one has its estimate, or once the runtime said it went on
        without it (its timeout), else the last one again. That is what lockstep without frames
        ahead shows, where the next frame comes only then."""
        if not self._frames_ahead:
            return self._raw_frames[-1]
        current = next((f for f in self._raw_frames if f[0] == self._returned_index), None)
        later = next((f for f in self._raw_frames if f[0] > self._returned_index), None)
        moved_on = self._answered_index == self._returned_index or self._returned_stamp_ns in self._went_on
        if later is not None and (moved_on or current is None):
            return later
        return current if current is not None else self._raw_frames[-1]

    def frame_index(self) -> int:
        """The source's number of the frame getImage() last returned, within the current pass
        (0 after a rewind); -1 before any. Without the runtime's numbers: frames received."""
        stamp_ns = self._returned_stamp_ns
        if stamp_ns is None:
            return -1
        with self._lock:
            known = stamp_ns in self._frame_numbers
            numbered = bool(self._frame_numbers)
        # No number yet, though the runtime sends them: the number's reader may have matched a
        # moment after the image's (a student started mid-run read frame 8 as frame 0, seen on
        # 2 loaded cores), or its message is a moment behind the frame: wait as for the others.
        if not known and (numbered or self._is_published(self._numbers_sub)):
            with self._lock:
                self._lock.wait_for(lambda: stamp_ns in self._frame_numbers, timeout=_GT_WAIT_S)
        with self._lock:
            return self._frame_numbers.get(stamp_ns, self._returned_index)

    def frame_stamp(self) -> float | None:
        return None if self._returned_stamp_ns is None else self._returned_stamp_ns / 1e9

    def get_ground_truth(self) -> list[float] | None:
        stamp_ns = self._returned_stamp_ns
        if stamp_ns is None:
            return None
        has_ground_truth = bool(self._ground_truth) or self._is_published(self._truth_sub)
        with self._lock:
            if has_ground_truth:  # its pose comes on another topic and may trail the image
                self._lock.wait_for(lambda: stamp_ns in self._ground_truth, timeout=_GT_WAIT_S)
            xyz = self._ground_truth.get(stamp_ns)
        return None if xyz is None else list(xyz)

    def _is_published(self, subscription: Subscription) -> bool:
        """A writer of its topic has matched ``subscription``, or the graph shows one. The graph
        alone is not enough: rmw_fastrtps's graph learns of a writer from another topic
        (``ros_discovery_info``), which can come after the writer matched, and a restarted
        student's first getGT() then did not wait for its ground truth and returned None
        (in 5 full test runs over three sessions; that this was the cause is not proven)."""
        matched: int = subscription.get_publisher_count()
        return matched > 0 or self._node.count_publishers(subscription.topic_name) > 0

    def camera_matrix(self) -> np.ndarray:
        def known() -> bool:
            return self._camera_matrix is not None

        with self._lock:
            found = self._lock.wait_for(known, timeout=_CAMERA_INFO_WAIT_S)
        if not found and self._node.count_publishers(topics.CAMERA_INFO.name) > 0:
            # A runtime publishes them (its writer is in the graph) and its latched message has
            # not come yet: on 2 loaded cores a student started after a source switch took over
            # 5 s and crashed here, beside a runtime that was serving it.
            print(
                f"WebGUI.getCameraMatrix(): still waiting for {topics.CAMERA_INFO.name} "
                f"(up to {_CAMERA_INFO_RUNTIME_WAIT_S:g} s more): the runtime publishes it",
                file=sys.stderr,
                flush=True,
            )
            with self._lock:
                found = self._lock.wait_for(known, timeout=_CAMERA_INFO_RUNTIME_WAIT_S)
        if not found:
            raise HalError(
                f"no camera intrinsics on {topics.CAMERA_INFO.name}: start your file with "
                "`visual-odom run` (or run `visual-odom serve`) so the runtime publishes them"
            )
        with self._lock:
            return self._camera_matrix.copy()  # type: ignore[union-attr]

    def show_image(self, image: object) -> None:
        checked = as_display_image(image)  # a bad image is refused even when nobody reads it
        if not self._debug_pub.get_subscription_count():  # nobody would read it: no scaling, no send
            return
        display = fit_pixels(fit_width(checked, topics.DEBUG_IMAGE_WIDTH), SHOWN_PIXELS)
        self._debug_pub.publish(encode_image(display, self._stamp_ns(), topics.CAMERA_FRAME_ID))

    def show_estimated_point(self, point: Sequence[float] | np.ndarray) -> None:
        x, y, z = as_point(point)
        msg = PointStamped()
        self._stamp(msg.header)
        msg.point.x, msg.point.y, msg.point.z = x, y, z
        self._point_pub.publish(msg)
        with self._lock:
            self._answered_index = self._returned_index
            self._lock.notify_all()
        if self._returned_at is not None:  # the first estimate of this frame
            self._processing_pub.publish(Float32(data=(time.perf_counter() - self._returned_at) * 1e3))
            self._returned_at = None

    def show_estimated_pose(self, pose: object) -> None:
        """Orientation first, on its own topic; then the point that pairs and paces the frame."""
        matrix = as_pose(pose)
        msg = PoseStamped(pose=pose_message(matrix))
        self._stamp(msg.header)
        self._pose_pub.publish(msg)
        self.show_estimated_point(matrix[:3, 3].tolist())

    def show_points(self, points: object, colors: object = None) -> None:
        """3D points (N×3, the estimates' frame) with optional RGB colours, stamped with the frame."""
        xyz, rgb = as_points(points, colors)
        if self._points_pub.get_subscription_count():  # nobody draws them (no viewer): skip
            self._points_pub.publish(encode_cloud(xyz, rgb, self._stamp_ns(), topics.WORLD_FRAME_ID))

    def _stamp(self, header: object) -> None:
        header.stamp.sec, header.stamp.nanosec = ns_to_stamp(self._stamp_ns())  # type: ignore[attr-defined]
        header.frame_id = topics.WORLD_FRAME_ID  # type: ignore[attr-defined]

    def _stamp_ns(self) -> int:
        """The stamp of the frame getImage() last returned (now, before the first)."""
        return self._returned_stamp_ns if self._returned_stamp_ns is not None else time.time_ns()

    def publish_loop_rate(self, rate_hz: float) -> None:
        """At most once per ``topics.LOOP_RATE_PERIOD_S``."""
        now = time.monotonic()
        if now - self._rate_published_at >= topics.LOOP_RATE_PERIOD_S:
            self._rate_published_at = now
            self._rate_pub.publish(Float32(data=float(rate_hz)))


def as_display_image(image: object) -> np.ndarray:
    """Gray or BGR uint8, or float in [0, 1] -> uint8 array to publish; else a clear error."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"showImage takes a numpy array (gray or BGR), got {type(image).__name__}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3))):
        raise ValueError(f"showImage takes an H×W gray or H×W×3 BGR image, got shape {image.shape}")
    if image.size == 0:
        raise ValueError("showImage got an empty image")
    if image.dtype == np.uint8:
        converted = image
    elif np.issubdtype(image.dtype, np.floating):
        if not np.all(np.isfinite(image)) or image.min() < 0.0 or image.max() > 1.0:
            raise ValueError(
                "showImage takes float images with values in [0, 1]; scale yours or convert to uint8"
            )
        converted = (image * 255.0 + 0.5).astype(np.uint8)
    else:
        raise TypeError(f"showImage takes uint8 or float images in [0, 1], got dtype {image.dtype}")
    return converted[:, :, 0] if converted.ndim == 3 and converted.shape[2] == 1 else converted


def fit_pixels(image: np.ndarray, max_pixels: int) -> np.ndarray:
    """``image`` scaled down (same aspect) to at most ``max_pixels`` pixels; as is when smaller."""
    height, width = image.shape[:2]
    if height * width <= max_pixels:
        return image
    factor = (max_pixels / (height * width)) ** 0.5
    size = (max(1, int(width * factor)), max(1, int(height * factor)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def as_pose(pose: object) -> np.ndarray:
    """A 4×4 or 3×4 [R|t] of finite numbers with a rotation R, or a clear ValueError."""
    matrix = np.asarray(pose, dtype=np.float64)
    if matrix.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"showEstimatedPose takes a 4×4 or 3×4 [R|t] matrix, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError("showEstimatedPose got a non-finite value; check your pose integration")
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or np.linalg.det(rotation) <= 0:
        raise ValueError("showEstimatedPose: the left 3×3 block is not a rotation matrix")
    return matrix


def as_point(point: object) -> tuple[float, float, float]:
    """[x, y, z] of finite numbers, or a clear ValueError."""
    try:
        values = [float(v) for v in np.asarray(point, dtype=np.float64).reshape(-1)]
    except (TypeError, ValueError) as err:
        raise ValueError(f"showEstimatedPoint takes [x, y, z] numbers, got {point!r}") from err
    if len(values) != 3:
        raise ValueError(f"showEstimatedPoint takes exactly 3 values [x, y, z], got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"showEstimatedPoint got a non-finite value {values}; check your pose integration")
    return values[0], values[1], values[2]


class LoopTimer:
    """``Frequency.tick``: sleep out the rest of the period and measure the real loop rate.

    In lockstep the sleep ends early when the next frame is there: the runtime holds each frame
    until the last one's estimate (or, sent ahead, the HAL does), so a 50 Hz loop (the exercise's
    default) would otherwise set the pace. Measured on 300 KITTI frames: 19.8 ms per frame with
    the full sleep, against the 8.4 ms the reference takes (6.3 s of a 7.7 s eval)."""

    def __init__(self) -> None:
        self._last: float | None = None
        self._rate_hz = 0.0
        self._lockstep = bool(os.environ.get(LOCKSTEP_ENV))

    def tick(self, ideal_rate: float) -> float:
        if ideal_rate <= 0:
            raise ValueError(f"Frequency.tick takes a positive rate in Hz, got {ideal_rate}")
        now = time.perf_counter()
        if self._last is not None:
            remaining = 1.0 / ideal_rate - (now - self._last)
            if remaining > 0 and self._lockstep:
                client().wait_for_new_frame(remaining)
            elif remaining > 0:
                time.sleep(remaining)
            now = time.perf_counter()
            instant = 1.0 / max(now - self._last, 1e-6)
            self._rate_hz = instant if self._rate_hz == 0.0 else 0.9 * self._rate_hz + 0.1 * instant
        self._last = now
        return self._rate_hz


_client: HalClient | None = None
_client_lock = threading.Lock()


def client() -> HalClient:
    """The process's HAL client, created on first use (so importing the HAL only inits rclpy)."""
    global _client
    with _client_lock:
        if _client is None:
            _client = HalClient()
        return _client
