"""The runtime: one ROS 2 node that puts a source on the bus and listens for the estimates.

For every frame it publishes bgr8 on ``/visual_odom/image_raw`` keeping the source's stamp;
with a bag it also republishes the bag's own topics with their recorded QoS, as
``ros2 bag play`` would. It implements ``RuntimeControls`` for the viewer.
"""

from __future__ import annotations

import importlib
import logging
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Literal

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.publisher import Publisher
from rclpy.topic_endpoint_info import TopicEndpointInfo
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Int64MultiArray

from ..bus import topics
from ..bus.dds import configure_middleware
from ..bus.images import encode_image
from ..bus.messages import FiniteMessages
from ..calibration import KITTI_EXERCISE_INTRINSICS, estimate_intrinsics
from ..errors import StudentCodeError
from ..hal import FRAMES_AHEAD_ENV, HAL_NODE_NAME, HAL_READS, LOCKSTEP_ENV, RUNTIME_TOPICS_ENV
from ..sources import FrameSource, SourceItem, open_source
from ..types import CameraIntrinsics, Frame, ns_to_stamp
from .controls import STALL_S, RuntimeListener, SourceStatus, StudentStatus, describe_student
from .playback import GateClosed, Playback
from .recorder import Recorder
from .reload import FileWatcher
from .student import StudentProcess

log = logging.getLogger("visual_odom")

LOCKSTEP_TIMEOUT_S = 10.0
SUBSCRIBER_WAIT_S = 30.0
DISCOVERY_SETTLE_S = 1.0
IN_FLIGHT_S = 1.0
STALL_CHECK_S = 0.5
PASS_START_WAIT_S = 10.0
"""Longest wait for a pass's first frame (a bag or video gives it in milliseconds)."""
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
        restart_student_each_pass: bool = False,
        wait_for_listener: bool = True,
        hold_timeout_s: float | None = SUBSCRIBER_WAIT_S,
        reload: bool = False,
        give_up: bool = False,
        frames_ahead: int = 0,
    ) -> None:
        """``wait_for_listener``: hold frame 0 until a node (the student's, or any with no
        student) subscribes to the input, or ``resume`` (Play); ``hold_timeout_s``: then play
        anyway (None: wait for Play). ``reload``: a saved change to the student's file is a new run.
        ``give_up``: in lockstep, end the input with ``LockstepGaveUp`` once the solution has
        let ``GIVE_UP_TIMEOUTS`` frames in a row time out (batch runs; a viewer waits on).
        ``frames_ahead``: in lockstep with a HAL student, send that many frames beyond the one it
        works on (``Playback.frames_ahead``), so the next frame is there when its estimate goes
        out (batch runs)."""
        configure_middleware()
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(
            "visual_odom_runtime", context=self.context, start_parameter_services=False
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.recorder = Recorder(ros_domain_id=self.context.get_domain_id())
        self._give_up = give_up
        self._frames_ahead = frames_ahead
        self._timeouts_in_a_row = 0
        self._calib = calib
        self._bridge = bridge
        self._lockstep_timeout_s = lockstep_timeout_s
        self._console_listeners: list[Callable[[str], None]] = []
        self._listeners: list[RuntimeListener] = []
        self._prepared: tuple[Frame, bytes] | None = None
        """The next frame and its message, encoded while the student worked on the last one."""
        self._walked_source: FrameSource | None = None
        """The source of the pass being walked (set on the playback thread at each pass start)."""
        self._sources: dict[str, FrameSource] = {}
        self._passthrough: dict[str, Publisher] = {}
        self._estimate_arrived = threading.Condition()
        self._intrinsics: CameraIntrinsics | None = None
        self._camera_info_msg: CameraInfo | None = None
        """The camera info last published (latched), which a new student's HAL is sent again."""
        self._wait_for_listener = wait_for_listener
        self._hold_timeout_s = hold_timeout_s
        self._run = 1
        self._run_lock = threading.RLock()
        """One run change at a time (Run button, a source switch, a reload, lockstep)."""
        self._hold_lock = threading.Lock()
        self._hold_token = 0
        self._waiting_for: str | None = None
        self._pass_started = threading.Event()
        """Set when the walk has read a new pass's first frame and announced its camera."""
        self._run_started_at = time.monotonic()
        # `play` (no bridge) offers no frames of its own: a runtime beside it sees no rival.
        self._image_pub = topics.IMAGE_RAW.publisher(self.node) if bridge else None
        self._frame_number_pub = topics.FRAME_NUMBER.publisher(self.node) if bridge else None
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
        self._restart_student_each_pass = restart_student_each_pass
        self._holds = source.kind != "live"  # live frames come when others send them: nothing to hold
        self.playback = Playback(
            source,
            self._emit,
            rate=rate,
            loop=loop,
            gate=self._wait_for_estimate,
            lockstep=lockstep,
            held=self._holds,
            on_pass_start=self._pass_start,
            before_pass=self._before_pass,
            prepare=self._prepare,
        )
        self.student = (
            StudentProcess(student_path, self._console_line, self._student_exited, student_args)
            if student_path
            else None
        )
        self._set_student_lockstep(lockstep)
        self._watcher = (
            FileWatcher(student_path, self._student_file_changed) if student_path and reload else None
        )
        self._spin_thread = threading.Thread(target=self.executor.spin, name="runtime-executor", daemon=True)
        self._closing = threading.Event()
        self._watch = threading.Thread(target=self._watch_bus_and_student, name="runtime-watch", daemon=True)
        self._qos_warned: set[tuple[str, str, bool]] = set()
        """(node, topic, publishes) of the QoS mismatches said."""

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
        """Serve the bus; announce the camera, start the student, play once someone listens.
        ``StudentCodeError`` if the student's file cannot start."""
        self._spin_thread_start()
        self.playback.start()
        self._await_pass_start()
        if self._bridge:
            self._say(f"run {self._run}: {self._describe_input(started=False)}")
        known = self._known_endpoints()
        if self.student is not None:
            self.student.start()
        self._hold_for_listener(known)
        if self._watcher is not None:
            self._watcher.start()
        self._watch.start()

    def _await_pass_start(self) -> None:
        """Until the walk has read the new pass's first frame and announced its camera (so a
        student started now reads the new camera, not the latched one of the last source)."""
        if self._holds and not self._pass_started.wait(timeout=PASS_START_WAIT_S):
            log.warning("%s gave no first frame within %.0f s", self.playback.source.name, PASS_START_WAIT_S)

    def _set_student_lockstep(self, on: bool) -> None:
        """What the student's next start is told: the topics we write, which its HAL matches
        before it makes its writers (hal.py), so its estimate writer says it is ready; and
        whether it runs in lockstep."""
        if self.student is None:
            return
        written = [
            topics.IMAGE_RAW.name,
            topics.CAMERA_INFO.name,
            topics.FRAME_NUMBER.name,
            *self._passthrough,
        ]
        self.student.env[RUNTIME_TOPICS_ENV] = ",".join(written)
        if on:
            self.student.env[LOCKSTEP_ENV] = "1"
        else:
            self.student.env.pop(LOCKSTEP_ENV, None)
        if on and self._frames_ahead:
            self.student.env[FRAMES_AHEAD_ENV] = str(self._frames_ahead)
        else:
            self.student.env.pop(FRAMES_AHEAD_ENV, None)

    def _settle(self, token: int, known: set[tuple[int, ...]]) -> None:
        """Our writers have matched the new readers; give the readers the same moment to match our
        writers, or a BEST_EFFORT reader drops the first messages (cf. `ros2 bag play --delay`).
        A HAL tells us when: its estimate writer appears once its readers matched ours (hal.py);
        ``known``, the endpoints there were before the student started, tells the new HAL's
        from the last run's, which stay in the graph a moment (a killed one, for its lease).
        That handshake took 74–87 ms in place of the 1 s settle, which was 1.0 s of a 5.6 s eval
        of 300 frames (bench/eval.py), and the settle was not always enough: a restarted
        student missed frames 0 and 1 (seen once in five full test runs). A ROS 2-direct node
        gives no such sign: it gets the whole settle."""
        settled = time.monotonic() + DISCOVERY_SETTLE_S
        while time.monotonic() < settled and self._hold_token == token:
            if self._hal_writer_matched(known):
                self._announce_camera_again()
                # A HAL takes the frames sent ahead in order (FRAMES_AHEAD_ENV) and pairs its
                # inputs by stamp; a ROS 2-direct node may pair the newest of each.
                self.playback.frames_ahead = self._frames_ahead
                return
            time.sleep(0.005)  # rclpy offers no event for a matched publisher
        self.playback.frames_ahead = 0
        time.sleep(max(0.0, settled - time.monotonic()))

    def _announce_camera_again(self) -> None:
        """The camera info once more, now that the HAL's reader has matched our writer: a late
        reader should get the latched message, but a student restarted from the page on 2
        loaded cores once waited over 30 s in getCameraMatrix() for it; a new message to a reader
        already matched needs no late-joiner delivery."""
        if self._camera_info_msg is not None and self._camera_info_pub is not None:
            self._camera_info_pub.publish(self._camera_info_msg)

    def _hal_writer_matched(self, known: set[tuple[int, ...]]) -> bool:
        """A HAL's estimate writer not in ``known`` (the endpoints there were before the student
        started) is in the graph and our reader has matched it, and each of our input writers has
        matched every reader the graph shows on its topic, among them a HAL reader not in
        ``known`` where a HAL reads it. The graph can show the HAL's estimate writer before its
        readers (discovery sends the two kinds apart), and one reader before another: a
        BEST_EFFORT writer drops what it sends before it matched, and a restarted student's
        getGT() found no ground truth for its frame (2 of 5 fresh-clone test runs; then, while
        only the readers the graph showed were checked, in 3 more full test runs, where the last
        run's HAL reader could still be in the graph)."""
        writers = self.node.get_publishers_info_by_topic(topics.ESTIMATED_POINT.name)
        matched: int = self._estimate_sub.get_publisher_count()
        if not (_new_hal_endpoint(writers, known) and matched >= len(writers)):
            return False
        inputs = [self._image_pub, self._frame_number_pub, self._camera_info_pub, *self._passthrough.values()]
        return all(
            self._matched_every_reader(p, hal_not_in=known if p.topic_name in HAL_READS else None)
            for p in inputs
            if p is not None
        )

    def _before_pass(self, number: int) -> None:
        """With ``restart_student_each_pass`` (the looping demo), every pass after the first is a
        new run: a fresh student process, so its estimate starts over with the frames
        (playback thread, before the pass's first frame; the listener hold of a Run, inline)."""
        if number == 1 or not self._restart_student_each_pass or self.student is None:
            return
        # The pass's last frame went out a moment ago: its estimate is still on its way (without
        # this wait every run of the demo had 99 of its 100 frames).
        self.wait_for_estimate_of_last_frame(IN_FLIGHT_S)
        self.recorder.reset()
        self._run += 1
        self._run_started_at = time.monotonic()
        self._say(f"run {self._run}: pass {number}: starting {self.student.path.name} afresh")
        self.student.stop()
        # The old process's readers leave the graph a moment after it ends: wait for that, or
        # its stale entry would pass for the new process listening.
        deadline = time.monotonic() + SUBSCRIBER_WAIT_S
        while self._input_readers() and time.monotonic() < deadline:
            time.sleep(0.02)  # rclpy offers no event for a subscriber leaving
        known = self._known_endpoints()
        try:
            self.student.start()
        except StudentCodeError:
            self._say_could_not_start()
            return
        deadline = time.monotonic() + SUBSCRIBER_WAIT_S
        while not self._listens(known) and time.monotonic() < deadline and not self._closing.is_set():
            time.sleep(0.02)  # rclpy offers no event for a new subscriber
        self._settle(self._hold_token, known)

    # --- holding frame 0 until someone listens
    def _known_endpoints(self) -> set[tuple[int, ...]]:
        """GIDs of the readers on our input topics and the writers of estimates there are now,
        before a student starts: the hold waits for new ones."""
        writers = self.node.get_publishers_info_by_topic(topics.ESTIMATED_POINT.name)
        return self._input_readers() | {tuple(w.endpoint_gid) for w in writers}

    def _input_readers(self) -> set[tuple[int, ...]]:
        """GIDs of the readers on our input topics that are not our own node's (the viewer's)."""
        gids: set[tuple[int, ...]] = set()
        for name in (topics.IMAGE_RAW.name, topics.CAMERA_INFO.name, *self._passthrough):
            gids.update(tuple(r.endpoint_gid) for r in self._foreign_readers(name))
        return gids

    def _foreign_readers(self, name: str) -> list[TopicEndpointInfo]:
        ours = (self.node.get_name(), self.node.get_namespace())
        return [
            r
            for r in self.node.get_subscriptions_info_by_topic(name)
            if (r.node_name, r.node_namespace) != ours
        ]

    def _listens(self, known: set[tuple[int, ...]]) -> bool:
        """A reader we did not know of (a new student's; with no student of ours, any) subscribes
        to an input topic, and our publisher has matched every reader the graph shows there."""
        publishers = {
            **({topics.IMAGE_RAW.name: self._image_pub} if self._image_pub else {}),
            **self._passthrough,
        }
        for name, publisher in publishers.items():
            new = [r for r in self._foreign_readers(name) if tuple(r.endpoint_gid) not in known]
            if new and self._matched_every_reader(publisher):
                return True
        return False

    def _matched_every_reader(
        self, publisher: Publisher, hal_not_in: set[tuple[int, ...]] | None = None
    ) -> bool:
        """Our publisher has matched every reader the graph shows on its topic, and, given
        ``hal_not_in`` (the known readers), the graph shows a HAL reader there that is not one of them."""
        readers = self.node.get_subscriptions_info_by_topic(publisher.topic_name)
        if hal_not_in is not None and not _new_hal_endpoint(readers, hal_not_in):
            return False
        return int(publisher.get_subscription_count()) >= len(readers)

    def _listener_words(self) -> str:
        topic = topics.IMAGE_RAW.name
        if self.student is not None:
            return f"{self.student.path.name} to subscribe to {topic}"
        return f"a node to subscribe to {topic} (start yours now)"

    def _hold_for_listener(self, known: set[tuple[int, ...]]) -> None:
        """Hold the source at frame 0 until someone listens, then play (Play cuts it short).
        Held, nothing goes out: not frame 0's ground truth either, which a late node would miss."""
        if not self._holds:
            return
        if not self._wait_for_listener:
            self._end_hold(None)
            return
        with self._hold_lock:
            self._hold_token += 1
            token = self._hold_token
            self._waiting_for = self._listener_words()
        self.playback.hold()
        threading.Thread(target=self._hold, args=(token, known), name="hold-frame-0", daemon=True).start()

    def _hold(self, token: int, known: set[tuple[int, ...]]) -> None:
        if self.student is None and self._listens(set()):
            self._end_hold(token)  # nodes already listen: no discovery to wait for
            return
        deadline = None if self._hold_timeout_s is None else time.monotonic() + self._hold_timeout_s
        while not self._listens(known):
            if self._hold_token != token:
                return
            if deadline is not None and (time.monotonic() > deadline or not self._student_may_answer()):
                log.warning("nobody subscribes to the input topics; playing anyway")
                self._end_hold(token)
                return
            time.sleep(0.02)  # rclpy offers no event for a new subscriber
        self._settle(token, known)
        self._end_hold(token)

    def _end_hold(self, token: int | None) -> None:
        """Play, unless a later hold (or a Pause) replaced hold ``token`` (None: any hold)."""
        with self._hold_lock:
            if token is not None and token != self._hold_token:
                return
            self._hold_token += 1
            self._waiting_for = None
        self.playback.resume()
        self.playback.release()

    def _watch_bus_and_student(self) -> None:
        """Say in the terminal (and the console) when a node's QoS cannot match one of our topics,
        when the student's loop stops answering frames, and when it answers again: the words the
        page shows."""
        stalled = False
        while not self._closing.wait(STALL_CHECK_S):
            self._say_qos_mismatches()
            if self.student is None:
                continue
            status = self.student_status()
            if status.no_estimate_s is not None and not stalled:
                name = Path(status.path or "").name
                self._say(
                    f"student code {name} {describe_student(status)}: frames keep coming", logging.WARNING
                )
            elif stalled and status.no_estimate_s is None and status.state == "running":
                self._say(f"student code {Path(status.path or '').name} estimates again")
            stalled = status.no_estimate_s is not None

    def _say_qos_mismatches(self) -> None:
        """Each mismatch once (a node that comes back mismatched is said again)."""
        found = {(m.node, m.topic, m.publishes): m for m in topics.qos_mismatches(self.node)}
        for key in sorted(found.keys() - self._qos_warned):
            mismatch = found[key]
            verb = "publishes" if mismatch.publishes else "subscribes to"
            self._say(
                f"node {mismatch.node} {verb} {mismatch.topic} with a QoS that cannot match the "
                f"runtime's ({mismatch.reason}), so nothing gets through: use the QoS of the "
                "README's Topics table (visual_odom.bus.topics)",
                logging.WARNING,
            )
        self._qos_warned = set(found)

    def close(self) -> None:
        """Stop everything. The playback thread ends before any source closes under it (a bag's
        sqlite connection closed while that thread reads it aborted the process); only a live
        source, which blocks that thread while it waits for frames, is closed first. The watch
        ends before the node goes: it reads the graph through it."""
        self._closing.set()
        if self._watch.is_alive():
            self._watch.join(timeout=2)
        if self._watcher is not None:
            self._watcher.stop()
        with self._hold_lock:
            self._hold_token += 1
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
            self.student.close()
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

    def _prepare(self, item: SourceItem) -> None:
        """Encode the frame before the lockstep gate: the student is still at work on the last
        one, so the 1.4 MB message is ready when its estimate comes (0.2–0.5 ms a frame)."""
        if item.frame is not None and self._image_pub is not None:
            self._prepared = (item.frame, _image_message(item.frame))

    def _emit(self, item: SourceItem) -> None:
        if item.passthrough is not None:
            name, raw = item.passthrough
            self._passthrough[name].publish(raw)
        if item.ground_truth is not None:
            self.recorder.add_ground_truth(item.ground_truth)
            for listener in self._listeners:
                listener.on_ground_truth(item.ground_truth)
        if item.frame is not None and self._image_pub is not None and self._frame_number_pub is not None:
            frame = item.frame
            self.recorder.add_frame(frame.stamp_ns, frame.number)
            self._frame_number_pub.publish(Int64MultiArray(data=[frame.stamp_ns, frame.number]))
            prepared, self._prepared = self._prepared, None
            message = prepared[1] if prepared is not None and prepared[0] is frame else _image_message(frame)
            self._image_pub.publish(message)
            walked = self._walked_source
            again = (
                partial(walked.frame_again, frame.number)
                if walked is not None and walked.reads_frames_again
                else None
            )
            for listener in self._listeners:
                listener.on_frame(frame, again)

    def _pass_start(self, source: FrameSource, first: Frame) -> None:
        """The walk read a pass's first frame (playback thread): announce the camera first."""
        self._walked_source = source  # the frames emitted next are its (playback.source may switch)
        if self._bridge:
            self._publish_intrinsics(source, first)
        self._pass_started.set()

    def _publish_intrinsics(self, source: FrameSource, first: Frame) -> None:
        intrinsics = resolve_intrinsics(source, self._calib, first)
        if intrinsics.width == 0:
            intrinsics = intrinsics._replace(width=first.image.shape[1], height=first.image.shape[0])
        if intrinsics != self._intrinsics:
            self._intrinsics = intrinsics
            msg = camera_info_message(intrinsics)
            msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(first.stamp_ns)
            assert self._camera_info_pub is not None  # frames go out, so it exists
            self._camera_info_msg = msg
            self._camera_info_pub.publish(msg)

    def _on_estimate(self, msg: object) -> None:
        estimate = self._points.point(msg)
        if estimate is None:
            return
        for listener in self._listeners:
            listener.on_estimate(estimate)
        if not self.recorder.add_estimate(estimate):
            return
        with self._estimate_arrived:
            self._estimate_arrived.notify_all()

    def _on_estimated_pose(self, msg: object) -> None:
        pose = self._poses.pose(msg)
        if pose is not None:
            self.recorder.add_orientation(pose)

    def _wait_for_estimate(self, frame: Frame) -> None:
        """Lockstep: hold the next frame (with frames ahead, the one after those) until the
        student estimated this one or a later one; at the timeout, say we went on without it."""
        outcome = self._wait_for_estimate_of(frame.stamp_ns, self._lockstep_timeout_s)
        if outcome != "timeout":
            self._timeouts_in_a_row = 0 if outcome == "arrived" else self._timeouts_in_a_row
            return
        self.recorder.lockstep_timeouts += 1
        self._timeouts_in_a_row += 1
        if self._frame_number_pub is not None:  # a HAL handing frames out in order moves on
            self._frame_number_pub.publish(
                Int64MultiArray(data=[frame.stamp_ns, frame.number, topics.WENT_ON])
            )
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
            while not self.recorder.answered_since_sent(stamp_ns):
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

    def _say(self, message: str, level: int = logging.INFO) -> None:
        """A runtime message, in the terminal (log) and in the page's console, in the same words."""
        log.log(level, message)
        for listener in list(self._console_listeners):
            listener(f"[visual-odom] {message}")

    def _student_exited(self, status: StudentStatus) -> None:
        with self._estimate_arrived:
            self._estimate_arrived.notify_all()
        name = Path(status.path or "").name
        words = describe_student(status)
        if status.state == "crashed":
            self._say(f"student code {name} {words}; the runtime keeps serving", logging.WARNING)
        else:
            self._say(f"student code {name} {words}")

    def _student_file_changed(self) -> None:
        """Reload on save (watcher thread): a new run of the file as saved."""
        assert self.student is not None
        self._say(f"{self.student.path.name} changed: a new run from frame 0")
        self.run_from_start()

    # --- RuntimeControls
    def source_status(self) -> SourceStatus:
        source = self.playback.source
        skipped, _ = self.recorder.frames_skipped()
        return SourceStatus(
            name=source.name,
            kind=source.kind,
            frame_index=self.playback.frames_emitted,
            frame_count=source.frame_count,
            rate_hz=self.playback.rate_hz,
            playback_rate=self.playback.rate,
            paused=self.playback.paused or self.playback.held,
            loop=self.playback.loop,
            finished=self.playback.finished.is_set(),
            has_ground_truth=source.has_ground_truth,
            run=self._run,
            waiting_for=self._waiting_for,
            lockstep=self.playback.lockstep,
            frames_skipped=skipped,
        )

    def student_status(self) -> StudentStatus:
        if self.student is None:
            return StudentStatus("none", None, None)
        status = self.student.status()._replace(reloads_on_save=self._watcher is not None)
        unanswered = self.recorder.unanswered_since
        if status.state == "running" and unanswered is not None:
            now = time.monotonic()
            if now - unanswered >= STALL_S:
                since = self.recorder.last_estimate_at or self._run_started_at
                status = status._replace(no_estimate_s=now - max(since, self._run_started_at))
        return status

    def pause(self) -> None:
        with self._hold_lock:  # a Pause ends the wait for a listener: it stays paused
            self._hold_token += 1
            self._waiting_for = None
        self.playback.pause()
        self.playback.release()

    def resume(self) -> None:
        self._end_hold(None)

    def step(self) -> None:
        self.playback.step()

    def restart_source(self) -> None:
        """Rewind alone: the student keeps running, with its state."""
        self._start_over()
        if self.student is not None and self.student.running:
            self._say(
                "source rewound to frame 0; your code keeps running with its state, so its estimate "
                "continues from where it was (Run from the start for a fresh run)"
            )

    def run_from_start(self, source: FrameSource | None = None) -> None:
        """A new run: stop the student, rewind (to ``source``, if given), forget what was recorded,
        announce the camera, start the student as its file is now, play once it listens."""
        with self._run_lock:
            if self.student is not None:
                self.student.stop()
            self._run += 1
            self._run_started_at = time.monotonic()
            self._pass_started.clear()
            with self._hold_lock:
                self._hold_token += 1  # a hold of the last run ends here
            self._start_over(source, held=self._holds)
            self._await_pass_start()
            self._say(f"run {self._run}: {self._describe_input()}")
            known = self._known_endpoints()
            if self.student is not None:
                try:
                    self.student.start()
                except StudentCodeError:
                    self._say_could_not_start()
            self._hold_for_listener(known)

    def _say_could_not_start(self) -> None:
        assert self.student is not None
        advice = (
            "fix the file and save: it runs again"
            if self._watcher
            else "fix the file and press Run from start"
        )
        self._say(
            f"{self.student.path.name} {describe_student(self.student.status())}; {advice}", logging.ERROR
        )

    def _describe_input(self, started: bool = True) -> str:
        source = self.playback.source
        text = f"{source.name} from frame 0"
        k = self._intrinsics
        if k is not None:
            text += f", {k.width}×{k.height}, fx {k.fx:.1f} fy {k.fy:.1f} cx {k.cx:.1f} cy {k.cy:.1f}"
        if self.student is not None:
            text += f", {self.student.path.name} started{' again' if started else ''}"
        return text

    def set_playback_rate(self, rate: float) -> None:
        self.playback.set_rate(rate)

    def set_loop(self, loop: bool) -> None:
        self.playback.set_loop(loop)

    def set_lockstep(self, on: bool) -> None:
        """Lockstep on or off, as a new run from frame 0 (so the run compares with ``eval``)."""
        self.playback.set_lockstep(on)
        self._set_student_lockstep(on)
        words = "on: every frame waits for its estimate" if on else "off: frames come at the source rate"
        self._say(f"lockstep {words}")
        self.run_from_start()

    def available_sources(self) -> list[str]:
        return list(self._sources)

    def switch_source(self, name: str) -> None:
        """Another source is a new run: the student starts again with its camera and frame size."""
        self.run_from_start(self._sources[name])

    def _start_over(self, source: FrameSource | None = None, held: bool | None = None) -> None:
        """Play from the start (of ``source``, if given), with nothing recorded and the
        intrinsics sent again."""
        self.recorder.reset()
        if source is not None:
            self._intrinsics = self._camera_info_msg = None
        self.playback.restart(source, held=held)

    def use_video(self, path: Path) -> None:
        source = open_source(video=path)
        self._add_source(source)
        self.switch_source(source.name)

    def restart_student(self) -> None:
        """The student alone starts again, at the source's current frame."""
        if self.student is None:
            return
        self.student.stop()
        self._run_started_at = time.monotonic()
        try:
            self.student.start()
        except StudentCodeError:
            self._say_could_not_start()
            raise
        self._say(
            f"{self.student.path.name} started again at frame {self.playback.frames_emitted} of the pass: "
            "its estimate starts there (Run from the start compares the whole trajectory)"
        )

    def stop_student(self) -> None:
        if self.student is not None and self.student.running:
            self.student.stop()
            self._say(f"student code {self.student.path.name} stopped by you")

    def add_console_listener(self, listener: Callable[[str], None]) -> None:
        self._console_listeners.append(listener)

    def add_listener(self, listener: RuntimeListener) -> bool:
        if self._image_pub is None:
            return False
        self._listeners.append(listener)
        return True


def _new_hal_endpoint(endpoints: list[TopicEndpointInfo], known: set[tuple[int, ...]]) -> bool:
    """One of ``endpoints`` is a HAL's and not one of ``known`` (GIDs): the new student's."""
    return any(e.node_name == HAL_NODE_NAME and tuple(e.endpoint_gid) not in known for e in endpoints)


def _image_message(frame: Frame) -> bytes:
    """The frame as the raw ``sensor_msgs/Image`` that goes out on ``topics.IMAGE_RAW``."""
    return encode_image(frame.image, frame.stamp_ns, topics.CAMERA_FRAME_ID)


def _rclpy_type(msgtype: str) -> type:
    """``sensor_msgs/msg/Image`` -> the rclpy message class."""
    package, _, name = msgtype.split("/")
    module = importlib.import_module(f"{package}.msg")
    msg_type: type = getattr(module, name)
    return msg_type
