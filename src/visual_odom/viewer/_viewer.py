"""The web viewer: a viser server fed by the runtime and the ROS 2 topics, driving ``RuntimeControls``.

Threads: the runtime hands over what it sends and receives itself (input frames, ground truth,
estimates: ``RuntimeListener``, on its playback and executor threads), and its executor runs our
subscription callbacks for what only the student sends (debug images, loop rate, 3D points);
both only store what arrived. The images thread encodes the panels and keeps every frame's
JPEG for the timeline (but a bag's input frames, which it reads again); the refresh thread
draws the scene (20 Hz), the status and the follow camera (5 Hz), errors, hints and alignment
(2 Hz) and the console. Viser's own threads serve the page and run the control handlers.

Page, top to bottom: Scene (legend, follow, fit all, top view), Images, the status lines, then
the tabs Timeline (errors, error plot, frame slider, step buttons, hints), Controls and Console.

When trajectories restart: both at a new run (the runtime's run number changes: Run from
start, a reload on save, lockstep switched, a source switch), the estimate then kept faded as a
previous run with its ATE (the last ``PAST_RUNS_KEPT``, for the same source); each one by itself
when its stamps go back in time (the source rewound or looped); both when the source changes
(which also drops the previous runs); the estimate alone when the student code alone is
restarted from the page; both with the Reset button.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import NamedTuple

import numpy as np
import rclpy.node
import viser
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from ..bus import topics
from ..bus.messages import FiniteMessages
from ..runtime.controls import FrameAgain, RuntimeControls, SourceStatus, StudentStatus
from ..trajectory.metrics import Alignment, umeyama_alignment
from ..types import Frame, StampedPose
from . import _hints as hints
from ._controls import MAX_UPLOAD_BYTES, Controls
from ._frames import FrameStore
from ._images import JPEG_QUALITY, ImagePanels, placeholder
from ._legend import ViewPanel
from ._panels import ConsolePanel, Errors, MetricsPanel, Rates, StatusPanel, errors_of, past_run_of
from ._points import PointsLayer
from ._scene import GRID_CELL_M, GRID_SECTION_M, TrajectoryScene
from ._timeline import Timeline
from ._trajectories import Pairs, PastRun, TrajectoryStore
from ._views import TOP_DIRECTION, fit_camera, fit_distance
from ._world import similarity_in_display

log = logging.getLogger(__name__)

SCENE_PERIOD_S = 0.05
STATUS_PERIOD_S = 0.2
METRICS_PERIOD_S = 0.5
LOOP_RATE_STALE_S = 3.0
"""A loop rate older than this is shown as unknown (the student stopped or never ticked)."""
RATE_WINDOW_S = 2.0
"""Source and estimate rates are counted over this sliding window."""
DEFAULT_VIEW_DIRECTION = np.array([35.0, 25.0, -30.0])
"""Fit all, for a tab that has not reported its camera yet: the initial camera's direction."""
HIDE_UPLOAD_TOAST_CSS = (
    # Viser's upload button announces "File uploaded successfully." in a toast of its own when
    # the bytes are in, before the runtime has even tried the file: the page's one message for an
    # upload is ours, under the button. The toast shows while uploading (its progress bar) and
    # goes once done (the check icon).
    "<style>.mantine-Notification-root:has(.tabler-icon-check){display:none !important}</style>"
)


class CameraView(NamedTuple):
    """A tab's camera as the page last reported it (display frame, viser's optical convention)."""

    client_id: int
    position: np.ndarray
    look_at: np.ndarray
    wxyz: np.ndarray
    fov_y: float
    aspect: float
    reported: float
    """``time.time()`` of the page's last report."""


PAST_RUNS_KEPT = 3
"""Previous runs' estimates kept (faded) to compare with the current one."""
NO_DEBUG_IMAGE = (
    "no debug image yet: call WebGUI.showImage(image) in your loop, or publish /webgui/image_debug"
)


class Viewer:
    """The exercise's web page, served by viser on ``host:port`` (or the next free port).

    Subscribes on ``node`` (which the caller spins) with its own callback group; the
    runtime's source and student process are driven through ``controls``.
    """

    def __init__(
        self,
        node: rclpy.node.Node,
        controls: RuntimeControls,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        max_upload_bytes: int = MAX_UPLOAD_BYTES,
    ) -> None:
        self._node = node
        self._controls = controls
        self._store = TrajectoryStore()
        self._frames = FrameStore()
        self._rate_lock = threading.Lock()
        self._loop_rate: tuple[float, float] | None = None  # (Hz, monotonic time received)
        self._estimate_times: deque[float] = deque()
        self._frame_times: deque[float] = deque()
        self._last_estimate: float | None = None  # monotonic time of the newest estimate
        self._timeline_lock = threading.Lock()
        self._viewing: int | None = None  # the frame the timeline shows; None: live
        self._picks = 0  # frames picked so far (a status read before the last pick is stale)
        self._pass_generation: int | None = None
        self._passes = 0  # passes of frames seen ("looping, pass N")
        self._pass_run: int | None = None  # the runtime's run of the last pass seen
        self._console_run: int | None = None  # the runtime's run of the console's last rule
        self._source_paused = False
        self._cameras_reported: set[int] = set()
        self._source_name: str | None = None
        self._has_ground_truth = False
        self._align = False
        self._alignment_shown = False
        self._source_run: int | None = None
        """The runtime's run number (``SourceStatus.run``): a new one keeps the last run faded."""
        self._past_runs: list[PastRun] = []
        self._past_lock = threading.Lock()
        self._student_state: str | None = None
        self._stop = threading.Event()
        logging.getLogger("websockets").setLevel(logging.WARNING)  # no line per tab connecting

        self._server = viser.ViserServer(host=host, port=port, label="Visual odometry", verbose=False)
        try:
            self._build_page(max_upload_bytes)
        except BaseException:
            self._server.stop()
            raise
        self._images.start()

        self._group = MutuallyExclusiveCallbackGroup()
        self._subscriptions = [
            topics.IMAGE_DEBUG.subscription(
                node,
                self._on_debug_image,
                raw=True,
                callback_group=self._group,
                newest_only=True,
            ),
            topics.LOOP_RATE.subscription(node, self._on_loop_rate, callback_group=self._group),
            topics.POINTS.subscription(node, self._points.offer, raw=True, callback_group=self._group),
        ]
        if not controls.add_listener(self):  # nothing handed over: read it all from the bus
            self._estimates = FiniteMessages(node, topics.ESTIMATED_POINT.name, log)
            self._truths = FiniteMessages(node, topics.GT_POSE.name, log)
            group = self._group
            self._subscriptions += [
                topics.IMAGE_RAW.subscription(node, self._on_input_image, raw=True, callback_group=group),
                topics.GT_POSE.subscription(node, self._on_ground_truth_message, callback_group=group),
                topics.ESTIMATED_POINT.subscription(node, self._on_estimate_message, callback_group=group),
            ]
        controls.add_console_listener(lambda line: self._console.add_line(line, self._frames.newest()))
        self._server.on_client_connect(self._client_connected)
        self._server.on_client_disconnect(lambda client: self._cameras_reported.discard(client.client_id))
        self._refresher = threading.Thread(target=self._refresh_loop, name="viewer-refresh", daemon=True)
        self._refresher.start()

    # --- the page
    def _build_page(self, max_upload_bytes: int) -> None:
        gui = self._server.gui
        gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
        gui.add_html(HIDE_UPLOAD_TOAST_CSS)
        with gui.add_folder("Scene"):
            self._view = ViewPanel(
                gui,
                on_follow=self._set_follow,
                on_fit=self._fit_view,
                grid_cell_m=GRID_CELL_M,
                grid_section_m=GRID_SECTION_M,
            )
        with gui.add_folder("Images"):
            quality = JPEG_QUALITY
            waiting_input = placeholder(f"waiting for {topics.IMAGE_RAW.name}")
            input_image = gui.add_image(waiting_input, label="Input", format="jpeg", jpeg_quality=quality)
            waiting_debug = placeholder(NO_DEBUG_IMAGE)
            debug_image = gui.add_image(waiting_debug, label="Debug", format="jpeg", jpeg_quality=quality)
        self._images = ImagePanels({"input": input_image, "debug": debug_image}, self._frames)
        self._status = StatusPanel(gui)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Timeline", viser.Icon.TIMELINE):
            self._metrics = MetricsPanel(gui)
            self._timeline = Timeline(
                self._server,
                on_pick=self._pick_frame,
                on_step=self._step,
                on_play=self._play,
                on_pause=self._pause,
            )
        with tabs.add_tab("Controls", viser.Icon.ADJUSTMENTS):
            self._page_controls = Controls(
                self._server,
                self._controls,
                on_source_changed=self._source_changed_from_page,
                on_student_restarted=self._student_restarted_from_page,
                on_reset=self._store.reset,
                on_clear_past_runs=self.clear_past_runs,
                on_align=self._set_align,
                on_play=self._go_live,
                downloads=self._downloads,
                max_upload_bytes=max_upload_bytes,
            )
            self._points = PointsLayer(self._server)
        with tabs.add_tab("Console", viser.Icon.TERMINAL):
            self._console = ConsolePanel(gui)
        self._scene = TrajectoryScene(self._server)

    @property
    def url(self) -> str:
        return f"http://{self._server.get_host()}:{self._server.get_port()}"

    def close(self) -> None:
        """Stop serving. The subscriptions stay until the node goes (they only store, and
        destroying them under a spinning executor breaks its wait set)."""
        self._stop.set()
        self._refresher.join(timeout=5.0)
        self._images.stop()
        self._page_controls.close()
        self._server.stop()

    # --- bus callbacks: store only
    def _on_debug_image(self, raw: bytes) -> None:
        self._images.offer("debug", raw)

    def _on_input_image(self, raw: bytes) -> None:
        stamp_ns = self._images.offer("input", raw)
        if stamp_ns is not None:
            self._store.add_frame(stamp_ns)
        self._count_frame()

    # --- what the runtime in this process hands over (``RuntimeListener``): taking its own
    # 1.4 MB frames back from the bus cost its process more than the rest of the viewer
    def on_frame(self, frame: Frame, again: FrameAgain | None) -> None:
        self._images.offer_frame("input", frame.stamp_ns, frame.image, again)
        self._store.add_frame(frame.stamp_ns)
        self._count_frame()

    def _count_frame(self) -> None:
        now = time.monotonic()
        with self._rate_lock:
            self._frame_times.append(now)

    def _on_ground_truth_message(self, msg: object) -> None:
        truth = self._truths.pose(msg)
        if truth is not None:
            self.on_ground_truth(truth)

    def on_ground_truth(self, truth: StampedPose) -> None:
        self._store.add_ground_truth(*truth)

    def _on_estimate_message(self, msg: object) -> None:
        estimate = self._estimates.point(msg)
        if estimate is not None:
            self.on_estimate(estimate)

    def on_estimate(self, estimate: StampedPose) -> None:
        self._store.add_estimate(estimate.stamp_ns, estimate.xyz)
        now = time.monotonic()
        with self._rate_lock:
            self._estimate_times.append(now)
            self._last_estimate = now

    def _on_loop_rate(self, msg: object) -> None:
        with self._rate_lock:
            self._loop_rate = (float(msg.data), time.monotonic())  # type: ignore[attr-defined]

    def _rates(self, source: SourceStatus | None = None, student: StudentStatus | None = None) -> Rates:
        """Rates over the last ``RATE_WINDOW_S``; source and estimates "–" while paused or ended,
        the student loop "–" as soon as our student's process is not running (crashed, stopped,
        could not start: its last rate, up to ``LOOP_RATE_STALE_S`` old, read as if it ran on)."""
        now = time.monotonic()
        stopped = source is not None and (source.paused or source.finished)
        with self._rate_lock:
            if student is not None and student.state not in ("none", "running"):
                self._loop_rate = None  # a new process's first tick sets it again
            source_hz = None if stopped else _window_rate(self._frame_times, now)
            estimate_hz = None if stopped else _window_rate(self._estimate_times, now)
            loop_hz = None
            if self._loop_rate is not None and now - self._loop_rate[1] < LOOP_RATE_STALE_S:
                loop_hz = self._loop_rate[0]
        return Rates(source_hz, loop_hz, estimate_hz)

    def _client_connected(self, client: viser.ClientHandle) -> None:
        client.camera.on_update(lambda camera: self._cameras_reported.add(camera.client.client_id))

    # --- page actions
    def _source_changed_from_page(self) -> None:
        self._store.reset()
        self.clear_past_runs()  # another sequence: its runs do not compare with these
        source = self._controls.source_status()
        self._source_name = source.name if source is not None else None

    def _student_restarted_from_page(self) -> None:
        self._store.reset_estimate()
        self._console.add_separator("student code restarted from the page", self._frames.newest())

    def _set_align(self, on: bool) -> None:
        self._align = on  # the refresh thread applies it: it alone draws the scene

    def _set_follow(self, on: bool) -> None:
        self._scene.follow = on

    def _fit_view(self, client: viser.ClientHandle, top: bool) -> None:
        """Frame every trajectory point in this tab (from above with ``top``); following stops,
        or it would move the scene out of the frame again."""
        if self._view.follow.value:
            self._view.follow.value = False  # type: ignore[misc]  # (viser's props hide the setter)
        self._scene.follow = False
        camera = client.camera
        reported = client.client_id in self._cameras_reported
        if top:
            direction = TOP_DIRECTION
        elif reported:
            direction = np.asarray(camera.look_at) - np.asarray(camera.position)
        else:
            direction = DEFAULT_VIEW_DIRECTION
        fov, aspect = (camera.fov, camera.aspect) if reported else (np.deg2rad(50.0), 1.5)
        position, look_at = fit_camera(self._scene.drawn_points(), direction, fov, aspect)
        with client.atomic():
            camera.position = position
            camera.look_at = look_at

    def _downloads(self, which: str) -> str:
        """The TUM text of ``estimated`` or ``groundtruth`` (the current runs)."""
        return self._store.estimate_tum() if which == "estimated" else self._store.ground_truth_tum()

    # --- the timeline (viser's thread pool)
    def _pick_frame(self, frame: int) -> None:
        """Show ``frame`` (clamped to the run); pauses a playing source."""
        newest = self._frames.newest()
        if newest is None:
            return
        if not self._source_paused:
            self._pause()
        frame = int(np.clip(frame, 0, newest))
        with self._timeline_lock:
            self._viewing = frame
            self._picks += 1
            self._show_frame(frame)

    def _step(self, direction: int) -> None:
        newest = self._frames.newest()
        if newest is None:
            return
        with self._timeline_lock:
            current = newest if self._viewing is None else self._viewing
        if direction < 0:
            self._pick_frame(current - 1)
        elif current < newest:
            self._pick_frame(current + 1)
        elif not self._source_paused:
            self._pick_frame(newest)  # playing: stop here first
        else:
            self._go_live()  # the next frame shows when it comes
            self._controls.step()

    def _pause(self) -> None:
        self._controls.pause()
        self._source_paused = True  # at once: a ▶ right after this must step, not pause again

    def _play(self) -> None:
        self._controls.resume()
        self._go_live()

    def _go_live(self) -> None:
        with self._timeline_lock:
            self._viewing = None
            self._show_frame(None)

    def _show_frame(self, frame: int | None) -> None:
        """Panels and scene at ``frame`` (None: live); holds the timeline lock."""
        self._images.show_frame(frame)
        stamp = None if frame is None else self._frames.stamp(frame)
        if stamp is None:
            self._scene.mark_frame(None, None)
        else:
            self._scene.mark_frame(*self._store.at(stamp))
        self._timeline.set_frames(self._frames.newest(), frame)

    # --- the refresh thread
    def _refresh_loop(self) -> None:
        next_status = next_metrics = 0.0
        while not self._stop.wait(SCENE_PERIOD_S):
            try:
                now = time.monotonic()
                if now >= next_status:
                    next_status = now + STATUS_PERIOD_S
                    self._refresh_status()
                self._refresh_scene()
                if now >= next_metrics:
                    next_metrics = now + METRICS_PERIOD_S
                    self._refresh_metrics()
                self._console.flush()
            except Exception:
                if self._stop.is_set():
                    return
                log.exception("viewer refresh failed")

    def _refresh_scene(self) -> None:
        scene = self._scene
        if self._alignment_shown and not self._align:
            scene.set_alignment(None)
            self._alignment_shown = False
        elif self._align and not self._alignment_shown:
            self._refresh_metrics()
        with self._past_lock:
            past = list(self._past_runs)
        scene.show_past_runs(past)
        gt = self._store.read_ground_truth(scene.ground_truth.next_read_start())
        est = self._store.read_estimate(scene.estimate.next_read_start())
        scene.update(gt, est, self._store.latest_ground_truth_pose())
        self._points.refresh(est.generation, scene.estimate.transform)
        scene.show_layer("points", self._points.visible)
        size = self._images.size("input")
        if size is not None:
            scene.set_frustum_aspect(size[0] / size[1])

    def _refresh_status(self) -> None:
        with self._timeline_lock:
            picks = self._picks  # a pick after this: the status below is from before its pause
        source = self._controls.source_status()
        student = self._controls.student_status()
        if source is not None:
            if self._source_name is not None and source.name != self._source_name:
                self._store.reset()
                self.clear_past_runs()  # another sequence: its runs do not compare with these
            self._source_name = source.name
            if self._source_run is not None and source.run != self._source_run:
                self._new_run(self._source_run)
            self._source_run = source.run
        self._follow_student_state(student)
        self._source_paused = bool(source and source.paused)
        self._has_ground_truth = bool(source and source.has_ground_truth)
        self._note_run(source)
        rates = self._rates(source, student)
        self._status.update(source, student, rates, self._passes)
        self._page_controls.refresh(source, student)
        with self._timeline_lock:
            if self._viewing is not None and not self._source_paused and self._picks == picks:
                self._viewing = None  # played (here or from another tab): live again
                self._show_frame(None)
            self._timeline.set_frames(self._frames.newest(), self._viewing)
            self._timeline.set_info(self._frame_info())
        self._view.update(self._scene.layers_shown())
        if self._scene.follow:
            self._keep_in_view()

    def _note_run(self, source: SourceStatus | None) -> None:
        """A rule in the console at each run start, numbered as the runtime's own "run N:" line
        (seen here before the student's first output: its process has only just started); and
        at each new pass of frames (a loop, a restart): a rule for a loop's pass, live timeline."""
        name = source.name if source is not None else "the live topics"
        if source is not None and source.run != self._console_run:
            self._console_run = source.run
            self._console.add_separator(f"run {source.run} · {name}", 0)
        generation = self._frames.generation
        if self._frames.count() == 0 or generation == self._pass_generation:
            return
        self._pass_generation = generation
        self._passes += 1
        run = source.run if source is not None else None
        if run == self._pass_run:  # the same run: a looping source's next pass
            self._console.add_separator(f"pass {self._passes} · {name}", 0)
        self._pass_run = run
        with self._timeline_lock:
            if self._viewing is not None:
                self._viewing = None
                self._show_frame(None)

    def _frame_info(self) -> str:
        """The timeline's line: the frame shown and its error."""
        newest = self._frames.newest()
        if newest is None:
            return "Waiting for the first frame."
        if self._viewing is None:
            state = "paused: ◀ ▶ step, ▶ at the end plays one more frame" if self._source_paused else "live"
            keys = "keys ← / → or P / N"
            return f"**Frame {newest}** ({state}) · drag the slider, or ◀ / ▶ ({keys}), to look back"
        stamp = self._frames.stamp(self._viewing)
        pose, estimate = self._store.at(stamp) if stamp is not None else (None, None)
        if pose is not None and estimate is not None:
            error = f"position error {float(np.linalg.norm(estimate - pose[0])):.3f} m"
        elif estimate is None:
            error = "no estimate for this frame"
        else:
            error = "no ground truth for this frame"
        return f"**Viewing frame {self._viewing}** (newest {newest}) · {error} · Play returns to live"

    def _keep_in_view(self) -> None:
        """Back off a following tab's camera when the recent trajectory would not fit in it."""
        centre, radius = self._scene.follow_sphere()
        for client in self._server.get_clients().values():
            if client.client_id not in self._cameras_reported:
                continue
            camera = client.camera
            position, look_at = np.asarray(camera.position), np.asarray(camera.look_at)
            distance = float(np.linalg.norm(look_at - position))
            needed = fit_distance(radius, camera.fov, camera.aspect)
            off_centre = float(np.linalg.norm(look_at - centre)) > 0.5 * radius
            if distance >= 0.8 * needed and not off_centre:
                continue
            direction = (look_at - position) / max(distance, 1e-9)
            with client.atomic():
                camera.position = centre - direction * max(distance, needed)
                camera.look_at = centre

    def _new_run(self, finished_run: int) -> None:
        """The runtime started a new run: keep the last one's estimate (faded, with its ATE),
        then start both trajectories and the debug image afresh."""
        positions = self._store.read_estimate(0).positions
        if len(positions) >= 2:
            pairs = self._store.pairs()
            past = past_run_of(finished_run, positions, errors_of(pairs, _fit(pairs)))
            with self._past_lock:
                self._past_runs = [*self._past_runs, past][-PAST_RUNS_KEPT:]
        self._store.reset()
        self._images.show_placeholder("debug", NO_DEBUG_IMAGE)

    def _follow_student_state(self, student: StudentStatus | None) -> None:
        """Grey the debug image once the student's process is gone: it is not live any more."""
        state = None if student is None else student.state
        if state != self._student_state and self._student_state == "running":
            caption = {
                "crashed": "stale: from before your code crashed",
                "stopped": "stale: your code was stopped",
                "finished": "your code finished: its last debug image",
                "could not start": "no debug image: your code could not start",
            }.get(state or "", "stale: your code is not running")
            self._images.grey_out("debug", caption)
        self._student_state = state

    def clear_past_runs(self) -> None:
        """Forget the previous runs' estimates (the page's Clear previous runs)."""
        with self._past_lock:
            self._past_runs = []

    def _refresh_metrics(self) -> None:
        pairs = self._store.pairs()
        fit = _fit(pairs)
        errors = errors_of(pairs, fit)
        gt_points, _ = self._store.counts()
        self._metrics.update(self._has_ground_truth, gt_points, errors)
        jumps = self._jumps()
        with self._timeline_lock:
            shown = self._viewing
        self._timeline.set_errors(errors.frames, errors.raw, errors.aligned, jumps, shown)
        self._timeline.set_hints(self._hint_lines(jumps))
        with self._past_lock:
            self._metrics.show_past_runs(list(self._past_runs))
        if self._align:
            self._scene.set_alignment(
                None if fit is None else similarity_in_display(fit.scale, fit.rotation, fit.translation)
            )
            self._alignment_shown = True

    def _jumps(self) -> list[hints.Jump]:
        stamps, positions = self._store.estimate_by_stamp()
        frames = [self._frames.frame_of(stamp) for stamp in stamps]
        known = [i for i, frame in enumerate(frames) if frame is not None]
        if not known:
            return []
        return hints.jumps(np.array([frames[i] for i in known]), positions[known])

    def _hint_lines(self, jumps: list[hints.Jump]) -> list[str]:
        lines = [hints.jump_line(j) for j in sorted(jumps, key=lambda j: -j.step_m)[: hints.SHOWN_JUMPS]]
        newest = self._frames.newest()
        if newest is None:
            return lines
        source = self._controls.source_status()
        student = self._controls.student_status()
        playing = source is not None and not (source.paused or source.finished)
        rates = self._rates(source, student)
        now = time.monotonic()
        with self._rate_lock:
            last = self._last_estimate
        stamps, _ = self._store.estimate_by_stamp()
        last_frame = self._frames.frame_of(stamps[-1]) if stamps else None
        frames_since = newest - (last_frame if last_frame is not None else -1)
        silent_s = (
            now - last if last is not None else (now - self._frame_times[0] if self._frame_times else 0.0)
        )
        if (
            student is not None
            and student.state != "none"
            and hints.is_silent(playing, frames_since, silent_s)
        ):
            lines.append(hints.silence_line(newest, last_frame, silent_s, student.state == "running"))
        if playing and hints.is_slow_loop(rates.loop_hz, rates.source_hz):
            assert rates.loop_hz is not None and rates.source_hz is not None
            lines.append(hints.slow_loop_line(newest, rates.loop_hz, rates.source_hz))
        skipped = skipped_frames(source, student)
        if skipped:
            lines.append(hints.skipped_line(newest, skipped))
        return lines

    # --- for tests and tools
    def reset_trajectories(self) -> None:
        """Empty both trajectories, as the page's Reset button does."""
        self._store.reset()

    def page_state(self) -> PageState:
        """What the page shows now, read back from the viewer's side of the page."""
        with self._timeline_lock:
            viewing = self._viewing
        rates = self._rates(self._controls.source_status(), self._controls.student_status())
        return PageState(
            loop_hz=rates.loop_hz,
            rates=rates,
            legend=self._view.entries_shown,
            cameras=self.cameras(),
            drawn_points=self._scene.drawn_points(),
            follow=self._scene.follow,
            timeline_frame=viewing,
            newest_frame=self._frames.newest(),
            hints=self._timeline.hints_text,
            console_lines=self._console.lines(),
            console_html=self._console.shown_html,
            uploads_kept=self._page_controls.uploads_kept(),
            alignment_shown=self._alignment_shown,
            estimate_drawn_scale=self._scene.estimate.drawn_scale,
            ground_truth_chunks=self._scene.ground_truth.chunk_count,
            image_errors={name: self._images.error(name) for name in ("input", "debug")},
            source_text=self._status.texts[0],
            student_text=self._status.texts[1],
            source_banner_html=self._status.banners_html[0],
            student_banner_html=self._status.banners_html[1],
            past_runs_text=self._metrics.past_runs_text,
            past_runs_drawn=self._scene.past_runs_drawn,
            image_notes={name: self._images.note(name) for name in ("input", "debug")},
        )

    def cameras(self) -> list[CameraView]:
        """The camera of every tab that has reported one."""
        views = []
        for client in self._server.get_clients().values():
            if client.client_id in self._cameras_reported:
                camera = client.camera
                views.append(
                    CameraView(
                        client.client_id,
                        np.array(camera.position),
                        np.array(camera.look_at),
                        np.array(camera.wxyz),
                        float(camera.fov),
                        float(camera.aspect),
                        float(camera.update_timestamp),
                    )
                )
        return views

    def errors(self) -> Errors:
        """The current errors of the paired frames (what the Status tab shows)."""
        pairs = self._store.pairs()
        return errors_of(pairs, _fit(pairs))

    def trajectory_counts(self) -> tuple[int, int]:
        """(ground-truth points, estimated points) of the current runs."""
        return self._store.counts()

    def frames_shown(self) -> dict[str, tuple[int, int | None]]:
        """Per image panel (``input``, ``debug``): frames displayed, stamp of the newest (ns)."""
        return {name: self._images.shown(name) for name in ("input", "debug")}


class PageState(NamedTuple):
    """The viewer's page as a test or tool reads it back."""

    loop_hz: float | None
    """The student's loop rate shown (``Frequency.tick``)."""
    rates: Rates
    """Source, loop and estimate rates as the status shows them (None: "–")."""
    legend: list[str]
    """Labels of the legend's entries shown."""
    cameras: list[CameraView]
    drawn_points: np.ndarray
    """Every trajectory point where the page draws it (N×3)."""
    follow: bool
    timeline_frame: int | None
    """The frame the timeline shows; None: live."""
    newest_frame: int | None
    hints: str
    """The hints' markdown under the timeline."""
    console_lines: list[str]
    console_html: str
    """The console panel's content as the page has it."""
    uploads_kept: list[str]
    """Names of the uploaded videos kept in the private upload folder."""
    alignment_shown: bool
    estimate_drawn_scale: float | None
    """Scale the estimate is drawn at: the Sim(3) fit's while aligned, else 1."""
    ground_truth_chunks: int
    image_errors: dict[str, str | None]
    """Per image panel (``input``, ``debug``): why its newest image is not shown, if it is not."""
    source_text: str
    """The Status tab's source line (markdown)."""
    student_text: str
    """The Status tab's student line (markdown): the same words as the terminal."""
    source_banner_html: str
    """What the source waits for, or the frames the student skipped ("" when neither)."""
    student_banner_html: str
    """The student's crash, failed start, stall or stop, highlighted ("" when none)."""
    past_runs_text: str
    """The previous runs with their ATE (markdown; "" with none)."""
    past_runs_drawn: list[int]
    """Run numbers of the previous runs drawn faded in the scene, newest first."""
    image_notes: dict[str, str | None]
    """Per image panel: what it says instead of a live image (placeholder, stale caption)."""


def _window_rate(times: deque[float], now: float) -> float | None:
    """Events per second over the last ``RATE_WINDOW_S`` (drops older times); None without two."""
    while times and times[0] < now - RATE_WINDOW_S:
        times.popleft()
    if len(times) < 2:
        return None
    return (len(times) - 1) / max(times[-1] - times[0], 1e-6)


def skipped_frames(source: SourceStatus | None, student: StudentStatus | None) -> int | None:
    """Frames the student skipped, where the runtime counts them: the hook for the student-loop
    work, read as a ``frames_skipped`` field of either status (absent: None)."""
    for status in (source, student):
        value = getattr(status, "frames_skipped", None)
        if isinstance(value, int):
            return value
    return None


def _fit(pairs: Pairs) -> Alignment | None:
    """The Sim(3) of the estimate onto the ground truth, when the pairs determine one."""
    if len(pairs.frames) < 3:
        return None
    try:
        return umeyama_alignment(pairs.estimate, pairs.ground_truth, with_scale=True)
    except (ValueError, np.linalg.LinAlgError):
        return None
