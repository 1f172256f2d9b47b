"""The runtime: one ROS 2 node that puts a source on the bus and listens for the estimates.

For every frame it publishes bgr8 on ``/visual_odom/image_raw`` keeping the source's stamp;
with a bag it also republishes the bag's own topics with their recorded QoS, as
``ros2 bag play`` would. It implements ``RuntimeControls`` for the viewer.
"""

from __future__ import annotations

import importlib
import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import CameraInfo

from ..bus import topics
from ..bus.dds import configure_middleware
from ..bus.images import encode_image
from ..bus.messages import FiniteMessages
from ..calibration import KITTI_EXERCISE_INTRINSICS, estimate_intrinsics
from ..hal import HAL_NODE_NAME, LOCKSTEP_ENV
from ..sources import FrameSource, SourceItem, open_source
from ..types import CameraIntrinsics, Frame, ns_to_stamp
from .controls import SourceStatus, StudentStatus
from .playback import GateClosed, Playback
from .recorder import Recorder
from .student import StudentProcess

log = logging.getLogger("visual_odom")

LOCKSTEP_TIMEOUT_S = 10.0
SUBSCRIBER_WAIT_S = 30.0
DISCOVERY_SETTLE_S = 1.0
IN_FLIGHT_S = 1.0
PEER_DISCOVERY_S = 1.0
"""How long ``other_runtimes`` listens for another runtime on the domain. Measured here, three
probes of a running ``serve``: in the graph after 0.0, 0.0 and 2.4 s; a runtime on this host is
caught at once by its lock (``claim_domain``), so this wait is for those on other hosts."""
GIVE_UP_TIMEOUTS = 3
"""Lockstep gives up after this many frame timeouts in a row with no estimate at all."""


class LockstepGaveUp(GateClosed):
    """The solution answered none of several frames in a row: waiting on would take hours."""


def resolve_intrinsics(
    source: FrameSource, calib: CameraIntrinsics | None, first: Frame | None
) -> CameraIntrinsics:
    """The bag's camera_info, else ``--calib``, else the exercise's KITTI matrix for bags and
    live topics, else (video) an estimate from the frame size."""
    if source.intrinsics is not None:
        return source.intrinsics
    if calib is not None:
        return calib
    if source.kind != "video":
        return KITTI_EXERCISE_INTRINSICS
    assert first is not None
    height, width = first.image.shape[:2]
    return estimate_intrinsics(width, height)


def camera_info_message(intrinsics: CameraIntrinsics) -> CameraInfo:
    msg = CameraInfo()
    msg.header.frame_id = topics.CAMERA_FRAME_ID
    msg.width, msg.height = intrinsics.width, intrinsics.height
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [float(v) for v in intrinsics.matrix.reshape(-1)]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    msg.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


LockstepOutcome = Literal["arrived", "no student", "abandoned", "timeout"]
"""How a wait for a frame's estimate ends: it came; our student is gone; the source restarted
or stopped; the timeout passed."""


class Runtime:
    """Source, bus, student process and recorder of one session (``source=None``: live topics)."""

    def __init__(
        self,
        source: FrameSource | None,
        *,
        calib: CameraIntrinsics | None = None,
        rate: float = 1.0,
        loop: bool = False,
        lockstep: bool = False,
        bridge: bool = True,
        student_path: Path | None = None,
        student_args: tuple[str, ...] = (),
        lockstep_timeout_s: float = LOCKSTEP_TIMEOUT_S,
        give_up: bool = False,
    ) -> None:
        """``give_up``: in lockstep, end the input with ``LockstepGaveUp`` once the solution has
        let ``GIVE_UP_TIMEOUTS`` frames in a row time out (batch runs; a viewer waits on)."""
        configure_middleware()
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("visual_odom_runtime", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.recorder = Recorder(ros_domain_id=self.context.get_domain_id())
        self._give_up = give_up
        self._timeouts_in_a_row = 0
        self._calib = calib
        self._bridge = bridge
        self._lockstep_timeout_s = lockstep_timeout_s
        self._lockstep = lockstep
        self._console_listeners: list[Callable[[str], None]] = []
        self._sources: dict[str, FrameSource] = {}
        self._passthrough: dict[str, object] = {}
        self._estimate_arrived = threading.Condition()
        self._intrinsics: CameraIntrinsics | None = None
        # `play` (no bridge) offers no frames of its own: a runtime beside it sees no rival.
        self._image_pub = topics.IMAGE_RAW.publisher(self.node) if bridge else None
        self._camera_info_pub = topics.CAMERA_INFO.publisher(self.node) if bridge else None
        self._points = FiniteMessages(self.node, topics.ESTIMATED_POINT.name, log)
        self._poses = FiniteMessages(self.node, topics.ESTIMATED_POSE.name, log)
        self._estimate_sub = topics.ESTIMATED_POINT.subscription(self.node, self._on_estimate)
        topics.ESTIMATED_POSE.subscription(self.node, self._on_estimated_pose)
        topics.PROCESSING_TIME.subscription(
            self.node, lambda msg: self.recorder.add_processing_time(msg.data)
        )
        if source is None:
            source = open_source(live=True, node=self.node)
        self._add_source(source)
        self.playback = Playback(
            source, self._emit, rate=rate, loop=loop, gate=self._wait_for_estimate if lockstep else None
        )
        written = [topics.IMAGE_RAW.name, topics.CAMERA_INFO.name, *self._passthrough]
        student_env = {LOCKSTEP_ENV: ",".join(written)} if lockstep else {}
        self.student = (
            StudentProcess(student_path, self._console_line, self._student_exited, student_args, student_env)
            if student_path
            else None
        )
        self._spin_thread = threading.Thread(target=self.executor.spin, name="runtime-executor", daemon=True)

    # --- life cycle
    def other_runtimes(self, listen_s: float = PEER_DISCOVERY_S) -> list[str]:
        """Nodes of other runtimes on our domain: those publishing frames on
        ``/visual_odom/image_raw`` (each runtime takes every estimate there and each student
        every runtime's frames, so two on one domain corrupt each other's results)."""
        self._spin_thread_start()
        own = (self.node.get_name(), self.node.get_namespace())
        deadline = time.monotonic() + listen_s
        while True:
            others = sorted(
                f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                for info in self.node.get_publishers_info_by_topic(topics.IMAGE_RAW.name)
                if (info.node_name, info.node_namespace) != own
            )
            if others or time.monotonic() >= deadline:
                return others
            time.sleep(0.05)  # rclpy offers no event for a new publisher in the graph

    def _spin_thread_start(self) -> None:
        if not self._spin_thread.is_alive() and self._spin_thread.ident is None:
            self._spin_thread.start()

    def start(self) -> None:
        self._spin_thread_start()
        if self.student is not None:
            self.student.start()
            self._wait_for_frame_subscriber()
        self.playback.start()

    def _wait_for_frame_subscriber(self) -> None:
        """Hold the first frame until the student's process listens (or gave up), so none is lost."""
        deadline = time.monotonic() + SUBSCRIBER_WAIT_S
        while not self._student_listens() and self._student_may_answer():
            if time.monotonic() > deadline:
                log.warning("student code subscribes to none of the input topics; playing anyway")
                return
            time.sleep(0.02)  # rclpy offers no event for a new subscriber
        # Our writers have matched the student's readers; give the readers the same moment to
        # match our writers, or a BEST_EFFORT reader drops the first messages (cf. `ros2 bag play --delay`).
        # In lockstep the HAL tells us when: its estimate writer appears once its readers matched
        # ours (hal.py). That handshake took 74–87 ms in place of the 1 s settle, which was
        # 1.0 s of a 5.6 s eval of 300 frames (bench/eval.py).
        settled = time.monotonic() + DISCOVERY_SETTLE_S
        while self._lockstep and time.monotonic() < settled:
            if self._hal_writer_matched():
                return
            time.sleep(0.005)
        time.sleep(max(0.0, settled - time.monotonic()))

    def _hal_writer_matched(self) -> bool:
        """A HAL's estimate writer is in the graph and our reader has matched it."""
        writers = self.node.get_publishers_info_by_topic(topics.ESTIMATED_POINT.name)
        matched: int = self._estimate_sub.get_publisher_count()
        return any(w.node_name == HAL_NODE_NAME for w in writers) and matched >= len(writers)

    def _student_listens(self) -> bool:
        """Some other node (not ours: the viewer shares it) subscribes to an input topic, and
        our publisher has matched every subscriber the graph shows there."""
        publishers = {
            **({topics.IMAGE_RAW.name: self._image_pub} if self._image_pub else {}),
            **self._passthrough,
        }
        for name, publisher in publishers.items():
            readers = self.node.get_subscriptions_info_by_topic(name)
            ours = (self.node.get_name(), self.node.get_namespace())
            foreign = [r for r in readers if (r.node_name, r.node_namespace) != ours]
            if foreign and publisher.get_subscription_count() >= len(readers):  # type: ignore[attr-defined]
                return True
        return False

    def close(self) -> None:
        """Stop everything. The playback thread ends before any source closes under it (a bag's
        sqlite connection closed while that thread reads it aborted the process); only a live
        source, which blocks that thread while it waits for frames, is closed first."""
        self.playback.stop(join=False)
        for source in self._sources.values():
            if source.kind == "live":
                source.close()
        self.playback.stop()
        if self.playback.running:
            log.warning("playback did not stop in time; leaving its source open")
        else:
            for source in self._sources.values():
                if source.kind != "live":
                    source.close()
        if self.student is not None:
            self.student.stop()
        self.executor.shutdown(timeout_sec=2)
        if self._spin_thread.is_alive():
            self._spin_thread.join(timeout=2)  # it checks the context once more on its way out
        self.node.destroy_node()
        self.context.try_shutdown()
        self.context.destroy()  # frees the DDS participant and its shared-memory segment

    # --- the bus
    def _add_source(self, source: FrameSource) -> None:
        self._sources[source.name] = source
        for topic in source.passthrough_topics:
            if topic.name not in self._passthrough:
                msg_type = _rclpy_type(topic.msgtype)
                self._passthrough[topic.name] = self.node.create_publisher(msg_type, topic.name, topic.qos)

    def _emit(self, item: SourceItem) -> None:
        if item.passthrough is not None:
            name, raw = item.passthrough
            self._passthrough[name].publish(raw)  # type: ignore[attr-defined]
        if item.ground_truth is not None:
            self.recorder.add_ground_truth(item.ground_truth)
        if item.frame is not None and self._image_pub is not None:
            if item.frame.number == 0:
                self._publish_intrinsics(item.frame)
            self.recorder.add_frame(item.frame.stamp_ns)
            frame = item.frame
            self._image_pub.publish(encode_image(frame.image, frame.stamp_ns, topics.CAMERA_FRAME_ID))

    def _publish_intrinsics(self, first: Frame) -> None:
        intrinsics = resolve_intrinsics(self.playback.source, self._calib, first)
        if intrinsics.width == 0:
            intrinsics = intrinsics._replace(width=first.image.shape[1], height=first.image.shape[0])
        if intrinsics != self._intrinsics:
            self._intrinsics = intrinsics
            msg = camera_info_message(intrinsics)
            msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(first.stamp_ns)
            assert self._camera_info_pub is not None  # frames go out, so it exists
            self._camera_info_pub.publish(msg)

    def _on_estimate(self, msg: object) -> None:
        estimate = self._points.point(msg)
        if estimate is None or not self.recorder.add_estimate(estimate):
            return
        with self._estimate_arrived:
            self._estimate_arrived.notify_all()

    def _on_estimated_pose(self, msg: object) -> None:
        pose = self._poses.pose(msg)
        if pose is not None:
            self.recorder.add_orientation(pose)

    def _wait_for_estimate(self, frame: Frame) -> None:
        """Lockstep: hold the next frame until the student estimated this one (or timeout)."""
        outcome = self._wait_for_estimate_of(frame.stamp_ns, self._lockstep_timeout_s)
        if outcome != "timeout":
            self._timeouts_in_a_row = 0 if outcome == "arrived" else self._timeouts_in_a_row
            return
        self.recorder.lockstep_timeouts += 1
        self._timeouts_in_a_row += 1
        if self._give_up and self._timeouts_in_a_row >= GIVE_UP_TIMEOUTS:
            waited = self._timeouts_in_a_row * self._lockstep_timeout_s
            raise LockstepGaveUp(
                f"no estimate on {topics.ESTIMATED_POINT.name} for {self._timeouts_in_a_row} frames in a row "
                f"({waited:.0f} s, up to frame {frame.number}); giving up: make your code call "
                "WebGUI.showEstimatedPoint (or publish a PointStamped stamped like the frame) for every frame"
            )
        log.warning(
            "lockstep: no estimate for frame %d within %.0f s; going on",
            frame.number,
            self._lockstep_timeout_s,
        )

    def wait_for_estimate_of_last_frame(self, timeout_s: float) -> None:
        if self.recorder.last_frame_stamp is not None:
            self._wait_for_estimate_of(self.recorder.last_frame_stamp, timeout_s)

    def _wait_for_estimate_of(self, stamp_ns: int, timeout_s: float) -> LockstepOutcome:
        """How the wait for the estimate of the frame stamped ``stamp_ns`` ended."""
        deadline = time.monotonic() + timeout_s
        generation = self.playback.generation
        with self._estimate_arrived:
            while not self.recorder.has_estimate_since_sent(stamp_ns):
                if not self._student_may_answer():
                    return "no student"
                if self.playback.generation != generation:
                    return "abandoned"
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return "timeout"
                # woken by each estimate; the short bound notices a student that has gone
                self._estimate_arrived.wait(timeout=min(remaining, 0.1))
        return "arrived"

    def student_gone(self) -> bool:
        """Our student process has ended (and its last messages have had time to arrive)."""
        return self.student is not None and not self._student_may_answer()

    def _student_may_answer(self) -> bool:
        """Our student process runs (or has just exited: its last messages may be in flight);
        without one of ours, a node started elsewhere may answer."""
        student = self.student
        if student is None or student.running:
            return True
        return student.exited_at is not None and time.monotonic() - student.exited_at < IN_FLIGHT_S

    # --- the student's output
    def _console_line(self, line: str) -> None:
        print(line, flush=True)
        for listener in list(self._console_listeners):
            listener(line)

    def _student_exited(self, code: int) -> None:
        with self._estimate_arrived:
            self._estimate_arrived.notify_all()
        if code == 0:
            message = f"student code {self.student.path.name} exited"  # type: ignore[union-attr]
        else:
            how = f"exit code {code}" if code > 0 else _signal_name(-code)  # a C++ crash: SIGSEGV
            name = self.student.path.name  # type: ignore[union-attr]
            message = f"student code {name} crashed ({how}); the runtime keeps serving"
        log.log(logging.WARNING if code else logging.INFO, message)
        for listener in list(self._console_listeners):
            listener(f"[visual-odom] {message}")

    # --- RuntimeControls
    def source_status(self) -> SourceStatus:
        source = self.playback.source
        return SourceStatus(
            name=source.name,
            kind=source.kind,
            frame_index=self.playback.frames_emitted,
            frame_count=source.frame_count,
            rate_hz=self.playback.rate_hz,
            playback_rate=self.playback.rate,
            paused=self.playback.paused,
            loop=self.playback.loop,
            finished=self.playback.finished.is_set(),
            has_ground_truth=source.has_ground_truth,
        )

    def student_status(self) -> StudentStatus:
        return self.student.status() if self.student else StudentStatus("none", None, None)

    def pause(self) -> None:
        self.playback.pause()

    def resume(self) -> None:
        self.playback.resume()

    def restart_source(self) -> None:
        self._start_over()

    def set_playback_rate(self, rate: float) -> None:
        self.playback.set_rate(rate)

    def set_loop(self, loop: bool) -> None:
        self.playback.set_loop(loop)

    def available_sources(self) -> list[str]:
        return list(self._sources)

    def switch_source(self, name: str) -> None:
        self._start_over(self._sources[name])

    def _start_over(self, source: FrameSource | None = None) -> None:
        """Play from the start (of ``source``, if given), with nothing recorded and the
        intrinsics sent again."""
        self.recorder.reset()
        self._intrinsics = None
        self.playback.restart(source)

    def use_video(self, path: Path) -> None:
        source = open_source(video=path)
        self._add_source(source)
        self.switch_source(source.name)

    def restart_student(self) -> None:
        if self.student is not None:
            self.student.restart()

    def stop_student(self) -> None:
        if self.student is not None:
            self.student.stop()

    def add_console_listener(self, listener: Callable[[str], None]) -> None:
        self._console_listeners.append(listener)


def _rclpy_type(msgtype: str) -> type:
    """``sensor_msgs/msg/Image`` -> the rclpy message class."""
    package, _, name = msgtype.split("/")
    module = importlib.import_module(f"{package}.msg")
    msg_type: type = getattr(module, name)
    return msg_type


def _signal_name(signum: int) -> str:
    """``SIGSEGV`` for 11: how a student process killed by a signal (a C++ crash) is reported."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"
