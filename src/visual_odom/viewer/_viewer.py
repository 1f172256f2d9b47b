"""The web viewer: a viser server fed from the ROS 2 topics and driving ``RuntimeControls``.

Threads: the runtime's executor runs our subscription callbacks, which only store what arrived
(newest image message, stamped positions, loop rate). The images thread encodes the panels;
the refresh thread draws the scene (20 Hz), the status (5 Hz), errors and alignment (2 Hz) and
the console. Viser's own threads serve the page and run the control handlers.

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
from ..runtime.controls import RuntimeControls, StudentStatus
from ..trajectory.metrics import Alignment, umeyama_alignment
from ._controls import MAX_UPLOAD_BYTES, Controls
from ._images import JPEG_QUALITY, ImagePanels, placeholder
from ._panels import ConsolePanel, Errors, MetricsPanel, Rates, StatusPanel, errors_of, past_run_of
from ._points import PointsLayer
from ._scene import TrajectoryScene
from ._trajectories import Pairs, PastRun, TrajectoryStore
from ._world import similarity_in_display

log = logging.getLogger(__name__)

SCENE_PERIOD_S = 0.05
STATUS_PERIOD_S = 0.2
METRICS_PERIOD_S = 0.5
LOOP_RATE_STALE_S = 3.0
"""A loop rate older than this is shown as unknown (the student stopped or never ticked)."""
ESTIMATE_RATE_WINDOW_S = 2.0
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
        self._rate_lock = threading.Lock()
        self._loop_rate: tuple[float, float] | None = None  # (Hz, monotonic time received)
        self._estimate_times: deque[float] = deque()
        self._source_name: str | None = None
        self._has_ground_truth = False
        self._align = False
        self._alignment_shown = False
        self._run: int | None = None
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
        self._estimates = FiniteMessages(node, topics.ESTIMATED_POINT.name, log)
        self._truths = FiniteMessages(node, topics.GT_POSE.name, log)
        self._subscriptions = [
            topics.IMAGE_RAW.subscription(
                node, self._on_input_image, raw=True, callback_group=self._group, newest_only=True
            ),
            topics.IMAGE_DEBUG.subscription(
                node,
                self._on_debug_image,
                raw=True,
                callback_group=self._group,
                newest_only=True,
            ),
            topics.GT_POSE.subscription(node, self._on_ground_truth, callback_group=self._group),
            topics.ESTIMATED_POINT.subscription(node, self._on_estimate, callback_group=self._group),
            topics.LOOP_RATE.subscription(node, self._on_loop_rate, callback_group=self._group),
            topics.POINTS.subscription(node, self._points.offer, raw=True, callback_group=self._group),
        ]
        controls.add_console_listener(self._console.add_line)
        self._refresher = threading.Thread(target=self._refresh_loop, name="viewer-refresh", daemon=True)
        self._refresher.start()

    # --- the page
    def _build_page(self, max_upload_bytes: int) -> None:
        gui = self._server.gui
        gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
        with gui.add_folder("Images"):
            quality = JPEG_QUALITY
            waiting_input = placeholder(f"waiting for {topics.IMAGE_RAW.name}")
            input_image = gui.add_image(waiting_input, label="Input", format="jpeg", jpeg_quality=quality)
            waiting_debug = placeholder(NO_DEBUG_IMAGE)
            debug_image = gui.add_image(waiting_debug, label="Debug", format="jpeg", jpeg_quality=quality)
        self._images = ImagePanels({"input": input_image, "debug": debug_image})
        tabs = gui.add_tab_group()
        with tabs.add_tab("Status", viser.Icon.GAUGE):
            self._status = StatusPanel(gui)
            self._metrics = MetricsPanel(gui)
        with tabs.add_tab("Controls", viser.Icon.ADJUSTMENTS):
            self._page_controls = Controls(
                self._server,
                self._controls,
                on_source_changed=self._source_changed_from_page,
                on_student_restarted=self._store.reset_estimate,
                on_reset=self._store.reset,
                on_clear_past_runs=self.clear_past_runs,
                on_align=self._set_align,
                on_follow=self._set_follow,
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

    def _on_ground_truth(self, msg: object) -> None:
        truth = self._truths.pose(msg)
        if truth is not None:
            self._store.add_ground_truth(*truth)

    def _on_estimate(self, msg: object) -> None:
        estimate = self._estimates.point(msg)
        if estimate is None:
            return
        self._store.add_estimate(estimate.stamp_ns, estimate.xyz)
        now = time.monotonic()
        with self._rate_lock:
            self._estimate_times.append(now)

    def _on_loop_rate(self, msg: object) -> None:
        with self._rate_lock:
            self._loop_rate = (float(msg.data), time.monotonic())  # type: ignore[attr-defined]

    def _rates(self) -> Rates:
        now = time.monotonic()
        with self._rate_lock:
            times = self._estimate_times
            while times and times[0] < now - ESTIMATE_RATE_WINDOW_S:
                times.popleft()
            estimate_hz = None
            if len(times) >= 2:
                estimate_hz = (len(times) - 1) / max(times[-1] - times[0], 1e-6)
            elif times:
                estimate_hz = 1.0 / ESTIMATE_RATE_WINDOW_S
            loop_hz = None
            if self._loop_rate is not None and now - self._loop_rate[1] < LOOP_RATE_STALE_S:
                loop_hz = self._loop_rate[0]
        return Rates(loop_hz, estimate_hz)

    # --- page actions
    def _source_changed_from_page(self) -> None:
        self._store.reset()
        self.clear_past_runs()  # another sequence: its runs do not compare with these
        source = self._controls.source_status()
        self._source_name = source.name if source is not None else None

    def _set_align(self, on: bool) -> None:
        self._align = on  # the refresh thread applies it: it alone draws the scene

    def _set_follow(self, on: bool) -> None:
        self._scene.follow = on

    def _downloads(self, which: str) -> str:
        """The TUM text of ``estimated`` or ``groundtruth`` (the current runs)."""
        return self._store.estimate_tum() if which == "estimated" else self._store.ground_truth_tum()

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
        size = self._images.size("input")
        if size is not None:
            scene.set_frustum_aspect(size[0] / size[1])

    def _refresh_status(self) -> None:
        source = self._controls.source_status()
        student = self._controls.student_status()
        if source is not None:
            if self._source_name is not None and source.name != self._source_name:
                self._store.reset()
                self.clear_past_runs()  # another sequence: its runs do not compare with these
            self._source_name = source.name
            if self._run is not None and source.run != self._run:
                self._new_run(self._run)
            self._run = source.run
        self._follow_student_state(student)
        self._has_ground_truth = bool(source and source.has_ground_truth)
        self._status.update(source, student, self._rates())
        self._page_controls.refresh(source, student)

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
        with self._past_lock:
            self._metrics.show_past_runs(list(self._past_runs))
        if self._align:
            self._scene.set_alignment(
                None if fit is None else similarity_in_display(fit.scale, fit.rotation, fit.translation)
            )
            self._alignment_shown = True

    # --- for tests and tools
    def reset_trajectories(self) -> None:
        """Empty both trajectories, as the page's Reset button does."""
        self._store.reset()

    def page_state(self) -> PageState:
        """What the page shows now, read back from the viewer's side of the page."""
        return PageState(
            loop_hz=self._rates().loop_hz,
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


def _fit(pairs: Pairs) -> Alignment | None:
    """The Sim(3) of the estimate onto the ground truth, when the pairs determine one."""
    if len(pairs.frames) < 3:
        return None
    try:
        return umeyama_alignment(pairs.estimate, pairs.ground_truth, with_scale=True)
    except (ValueError, np.linalg.LinAlgError):
        return None
