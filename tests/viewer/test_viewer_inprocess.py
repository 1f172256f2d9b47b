"""The viewer in this process: real rclpy publishers of our own, a small RuntimeControls, a real browser.

What the runtime would do is played by ``FakeControls`` (status values, recorded calls, a video
check with OpenCV); everything else is the real thing: Fast DDS over loopback, viser, chromium.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float32

from conftest import KITTI_FIXTURE, wait_until
from visual_odom.bus import topics
from visual_odom.bus.images import encode_image
from visual_odom.errors import VideoError
from visual_odom.runtime.controls import SourceStatus, StudentStatus
from visual_odom.types import ns_to_stamp
from visual_odom.viewer import Viewer
from visual_odom.viewer._viewer import NO_DEBUG_IMAGE, CameraView
from visual_odom.viewer._views import in_view

SEC = 1_000_000_000
T0 = 1_700_000_000 * SEC
UPLOAD_LIMIT = 64 * 1024
SCREENSHOTS = KITTI_FIXTURE.parents[1] / "build" / "screenshots"
"""Screenshots of the features, saved by the tests (two of them are in the README, via docs/)."""
SCREENSHOTS.mkdir(parents=True, exist_ok=True)


def wait_for(predicate: Callable[[], object], timeout: float = 20.0, what: str = "condition") -> None:
    """Wait for state that no event announces (another node's callbacks), up to ``timeout``."""
    assert wait_until(predicate, timeout), f"timed out waiting for {what}"


class FakeControls:
    """The runtime's side of ``RuntimeControls``, as data: tests set the status and see the calls."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.sources = ["bag kitti00"]
        self.reset_status()
        self.calls: list[tuple[str, object]] = []
        self.called = threading.Condition(self.lock)
        self.listeners: list[Callable[[str], None]] = []

    def reset_status(self) -> None:
        """What every test starts from: frame 42 of 100 of the bag, the student running; the run
        number stays (a runtime's never goes back: 2 → 0 would read as a new run, whose reset
        of the debug panel could land in the next test)."""
        run = self.source.run if hasattr(self, "source") else 0
        self.source = SourceStatus("bag kitti00", "bag", 42, 100, 10.0, 1.0, False, False, False, True, run)
        self.student = StudentStatus("running", None, "/tmp/exercise.py")

    def _record(self, name: str, arg: object = None) -> None:
        with self.called:
            self.calls.append((name, arg))
            self.called.notify_all()

    def wait_for_call(self, name: str, timeout: float = 10.0) -> object:
        with self.called:
            assert self.called.wait_for(lambda: any(n == name for n, _ in self.calls), timeout), name
            return next(arg for n, arg in self.calls if n == name)

    def source_status(self) -> SourceStatus:
        with self.lock:
            return self.source

    def student_status(self) -> StudentStatus:
        with self.lock:
            return self.student

    def pause(self) -> None:
        self._record("pause")

    def resume(self) -> None:
        self._record("resume")

    def step(self) -> None:
        self._record("step")

    def restart_source(self) -> None:
        self._record("restart_source")

    def run_from_start(self) -> None:
        with self.lock:
            self.source = self.source._replace(run=self.source.run + 1, frame_index=0)
        self._record("run_from_start")

    def set_lockstep(self, on: bool) -> None:
        with self.lock:
            self.source = self.source._replace(lockstep=on)
        self._record("set_lockstep", on)

    def set_playback_rate(self, rate: float) -> None:
        self._record("set_playback_rate", rate)

    def set_loop(self, loop: bool) -> None:
        self._record("set_loop", loop)

    def available_sources(self) -> list[str]:
        with self.lock:
            return list(self.sources)

    def switch_source(self, name: str) -> None:
        with self.lock:
            self.source = self.source._replace(name=name)
        self._record("switch_source", name)

    def use_video(self, path: Path) -> None:
        capture = cv2.VideoCapture(str(path))
        ok, _ = capture.read()
        capture.release()
        if not ok:
            raise VideoError(
                f"{path.name} holds no frames OpenCV can decode; upload an mp4, avi, mkv or mov video"
            )
        name = f"video {path.name}"
        with self.lock:
            self.sources.append(name)
            self.source = SourceStatus(name, "video", 0, 40, 10.0, 1.0, False, False, False, False)
        self._record("use_video", path)

    def restart_student(self) -> None:
        self._record("restart_student")

    def stop_student(self) -> None:
        self._record("stop_student")

    def add_console_listener(self, listener: Callable[[str], None]) -> None:
        self.listeners.append(listener)

    def add_listener(self, listener: object) -> bool:
        return False  # the tests publish frames, truth and estimates on the topics themselves

    def print(self, line: str) -> None:
        for listener in self.listeners:
            listener(line)


class Bus:
    """Our publishers on the exercise's topics, in a context of their own."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("viewer_test_publisher", context=self.context)
        self.image = topics.IMAGE_RAW.publisher(self.node)
        self.debug = topics.IMAGE_DEBUG.publisher(self.node)
        self.gt = topics.GT_POSE.publisher(self.node)
        self.estimate = topics.ESTIMATED_POINT.publisher(self.node)
        self.loop_rate = topics.LOOP_RATE.publisher(self.node)
        self.points = topics.POINTS.publisher(self.node)

    def wait_for_viewer(self, viewer_node: Node) -> None:
        """Both sides matched: a BEST_EFFORT reader drops what comes before it knows the writer."""
        publishers = (self.image, self.debug, self.gt, self.estimate, self.loop_rate, self.points)
        for publisher in publishers:
            wait_for(
                lambda p=publisher: p.get_subscription_count() >= 1,
                what=f"a subscriber on {publisher.topic_name}",
            )
        for subscription in viewer_node.subscriptions:
            wait_for(
                lambda s=subscription: s.get_publisher_count() >= 1,
                what=f"a publisher on {subscription.topic_name}",
            )

    def publish_pose(self, stamp_ns: int, xyz: tuple[float, float, float]) -> None:
        msg = PoseStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(stamp_ns)
        msg.header.frame_id = topics.WORLD_FRAME_ID
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
        msg.pose.orientation.w = 1.0
        self.gt.publish(msg)

    def publish_estimate(self, stamp_ns: int, xyz: tuple[float, float, float]) -> None:
        msg = PointStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(stamp_ns)
        msg.header.frame_id = topics.WORLD_FRAME_ID
        msg.point.x, msg.point.y, msg.point.z = xyz
        self.estimate.publish(msg)

    def publish_image(self, stamp_ns: int, image: np.ndarray, debug: bool = False) -> None:
        (self.debug if debug else self.image).publish(encode_image(image, stamp_ns, topics.CAMERA_FRAME_ID))

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


class ViewerUnderTest:
    """A Viewer on a node of its own, spun like the runtime spins its node."""

    def __init__(self) -> None:
        self.controls = FakeControls()
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("viewer_under_test", context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self.viewer = Viewer(self.node, self.controls, port=0, max_upload_bytes=UPLOAD_LIMIT)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.viewer.close()
        self.executor.shutdown(timeout_sec=2)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def bus() -> Iterator[Bus]:
    bus = Bus()
    yield bus
    bus.close()


@pytest.fixture(scope="module")
def shared_viewer(bus: Bus) -> Iterator[ViewerUnderTest]:
    under_test = ViewerUnderTest()
    bus.wait_for_viewer(under_test.node)
    yield under_test
    under_test.close()


@pytest.fixture
def under_test(shared_viewer: ViewerUnderTest) -> ViewerUnderTest:
    """The module's viewer with empty trajectories (what the page's Reset button does)."""
    with shared_viewer.controls.lock:
        shared_viewer.controls.reset_status()  # no test depends on what an earlier one clicked
    # The viewer has taken that status (a source switched back empties the trajectories) ...
    wait_for(
        lambda: (
            "bag kitti00" in (text := shared_viewer.viewer.page_state().source_text)
            and "Frames sent 42 of 100" in text
        ),
        what="the viewer on the reset status",
    )
    shared_viewer.viewer.reset_trajectories()  # ... before they are emptied for this test
    return shared_viewer


def kitti_truth(count: int) -> np.ndarray:
    rows = np.loadtxt(KITTI_FIXTURE / "poses.txt")[:count]
    return rows.reshape(-1, 3, 4)[:, :, 3]


def publish_run(
    bus: Bus, viewer: Viewer, truth: np.ndarray, estimate: np.ndarray, start_ns: int = T0, already: int = 0
) -> None:
    """Publish poses and estimates in bursts the subscriber's depth-10 queues hold, waiting for
    the viewer to take each burst (``already``: points of the run published before)."""
    for k, (p, q) in enumerate(zip(truth, estimate, strict=True)):
        bus.publish_pose(start_ns + k * SEC // 10, tuple(p))
        bus.publish_estimate(start_ns + k * SEC // 10, tuple(q))
        if k % 5 == 4 or k == len(truth) - 1:
            expected = (already + k + 1, already + k + 1)
            wait_for(lambda: viewer.trajectory_counts() == expected, what=f"{expected} points")


# --- the bus side


def test_estimates_pair_with_ground_truth_and_the_fit_removes_scale(
    bus: Bus, under_test: ViewerUnderTest
) -> None:
    viewer = under_test.viewer
    truth = kitti_truth(30)
    publish_run(bus, viewer, truth, 0.25 * truth)  # a monocular estimate: right shape, wrong scale
    errors = viewer.errors()
    assert len(errors.raw) == 30
    assert errors.aligned is not None and float(errors.aligned.max()) < 1e-3
    np.testing.assert_allclose(errors.raw, 0.75 * np.linalg.norm(truth, axis=1), atol=1e-6)


def test_a_source_that_starts_again_starts_the_trajectories_again(
    bus: Bus, under_test: ViewerUnderTest
) -> None:
    viewer = under_test.viewer
    truth = kitti_truth(40)
    publish_run(bus, viewer, truth, truth, start_ns=T0 + 100 * SEC)
    publish_run(bus, viewer, truth[:5], truth[:5], start_ns=T0 + 100 * SEC)  # restarted: same stamps again
    assert viewer.trajectory_counts() == (5, 5)
    assert float(viewer.errors().raw.max()) == 0.0


def test_a_new_run_keeps_the_last_estimate_faded_with_its_ate_until_cleared(
    bus: Bus, under_test: ViewerUnderTest
) -> None:
    viewer, controls = under_test.viewer, under_test.controls
    viewer.clear_past_runs()
    truth = kitti_truth(20)
    publish_run(bus, viewer, truth, 0.5 * truth, start_ns=T0 + 200 * SEC)
    run = controls.source_status().run
    controls.run_from_start()  # what Run, a save or Lockstep does in the runtime
    wait_for(lambda: viewer.page_state().past_runs_drawn == [run], what="the last run drawn faded")
    wait_for(lambda: viewer.trajectory_counts() == (0, 0), what="empty trajectories for the new run")
    ate = float(np.sqrt(np.mean(np.sum((0.5 * truth) ** 2, axis=1))))
    wait_for(
        lambda: (
            f"run {run}: ATE {ate:.3f} m · aligned 0.000 m · 20 frames" in viewer.page_state().past_runs_text
        )
    )
    assert viewer.page_state().image_notes["debug"] == NO_DEBUG_IMAGE
    publish_run(bus, viewer, truth, truth, start_ns=T0 + 200 * SEC)
    controls.run_from_start()
    wait_for(lambda: viewer.page_state().past_runs_drawn == [run + 1, run], what="two runs, newest first")
    viewer.clear_past_runs()  # the page's Clear previous runs
    wait_for(lambda: viewer.page_state().past_runs_drawn == [], what="no previous run drawn")
    assert viewer.page_state().past_runs_text == "" or wait_until(
        lambda: viewer.page_state().past_runs_text == ""
    )


def test_the_debug_image_greys_once_the_student_is_gone(bus: Bus, under_test: ViewerUnderTest) -> None:
    viewer, controls = under_test.viewer, under_test.controls
    shown, _ = viewer.frames_shown()["debug"]
    bus.publish_image(T0, np.full((376, 1241, 3), 200, dtype=np.uint8), debug=True)
    wait_for(lambda: viewer.frames_shown()["debug"][0] > shown, what="a debug image shown")
    assert viewer.page_state().image_notes["debug"] is None  # live
    with controls.lock:
        controls.student = StudentStatus(
            "crashed", 1, "/tmp/exercise.py", "ZeroDivisionError: x (exercise.py:3)"
        )
    try:
        wait_for(lambda: viewer.page_state().image_notes["debug"] == "stale: from before your code crashed")
        assert (
            "crashed (exit code 1): ZeroDivisionError: x (exercise.py:3)"
            in viewer.page_state().student_banner_html
        )
    finally:
        with controls.lock:
            controls.student = StudentStatus("running", None, "/tmp/exercise.py")


def test_image_panels_show_the_newest_frame_at_a_bounded_rate(bus: Bus, under_test: ViewerUnderTest) -> None:
    viewer = under_test.viewer
    shown_before, _ = viewer.frames_shown()["input"]
    image = np.zeros((376, 1241, 3), dtype=np.uint8)
    started = time.monotonic()
    slowest_publish = 0.0
    last = T0
    for k in range(60):
        image[:, :, 1] = 4 * k
        last = T0 + 200 * SEC + k * SEC // 100
        t = time.monotonic()
        bus.publish_image(last, image)
        slowest_publish = max(slowest_publish, time.monotonic() - t)
    wait_for(lambda: viewer.frames_shown()["input"][1] == last, what="the newest frame on the panel")
    elapsed = time.monotonic() - started
    shown = viewer.frames_shown()["input"][0] - shown_before
    assert 1 <= shown <= 15 * elapsed + 2  # ~15 Hz at most, never one per message
    assert slowest_publish < 0.5  # a publisher never waits for the viewer


def test_the_loop_rate_and_console_reach_the_page_state(bus: Bus, under_test: ViewerUnderTest) -> None:
    viewer = under_test.viewer
    msg = Float32()
    msg.data = 48.5
    bus.loop_rate.publish(msg)
    wait_for(lambda: viewer.page_state().loop_hz == pytest.approx(48.5), what="the loop rate")
    under_test.controls.print("hello from the student")
    wait_for(lambda: "hello from the student" in viewer.page_state().console_html, what="the console line")


def test_each_run_starts_with_a_console_rule_numbered_as_the_runtime_numbers_it(
    under_test: ViewerUnderTest,
) -> None:
    viewer, controls = under_test.viewer, under_test.controls
    controls.run_from_start()
    run = controls.source_status().run
    wait_for(lambda: f"run {run} · bag kitti00" in viewer.page_state().console_lines, what="the run's rule")
    controls.print(f"[visual-odom] run {run}: bag kitti00 from frame 0")
    controls.print("the student's first line")
    lines = viewer.page_state().console_lines
    assert lines.index(f"run {run} · bag kitti00") < lines.index("the student's first line")


def test_the_loop_rate_reads_none_as_soon_as_the_student_is_gone(
    bus: Bus, under_test: ViewerUnderTest
) -> None:
    viewer, controls = under_test.viewer, under_test.controls
    msg = Float32()
    msg.data = 47.5
    bus.loop_rate.publish(msg)
    wait_for(lambda: viewer.page_state().loop_hz == pytest.approx(47.5), what="the loop rate")
    with controls.lock:
        controls.student = StudentStatus("crashed", 1, "/tmp/exercise.py", "ZeroDivisionError: x")
    try:
        assert viewer.page_state().loop_hz is None  # not its last rate, up to 3 s old
        wait_for(lambda: "Student loop –" in viewer.page_state().source_text, what="Student loop –")
    finally:
        with controls.lock:
            controls.student = StudentStatus("running", None, "/tmp/exercise.py")
    bus.loop_rate.publish(msg)  # the new process's first tick
    wait_for(lambda: viewer.page_state().loop_hz == pytest.approx(47.5), what="the new process's rate")


def test_rates_come_from_a_sliding_window_and_read_none_while_paused_or_ended(
    bus: Bus, under_test: ViewerUnderTest
) -> None:
    viewer = under_test.viewer
    image = np.zeros((20, 40, 3), dtype=np.uint8)
    for k in range(12):
        bus.publish_image(T0 + 500 * SEC + k * SEC // 10, image)
        bus.publish_estimate(T0 + 500 * SEC + k * SEC // 10, (0.0, 0.0, float(k)))
    wait_for(lambda: viewer.page_state().rates.source_hz is not None, what="a source rate")
    wait_for(lambda: viewer.page_state().rates.estimate_hz is not None, what="an estimate rate")
    for change in ({"paused": True}, {"finished": True}):
        with under_test.controls.lock:
            playing = under_test.controls.source
            under_test.controls.source = playing._replace(**change)
        try:
            rates = viewer.page_state().rates
            assert rates.source_hz is None and rates.estimate_hz is None
        finally:
            with under_test.controls.lock:
                under_test.controls.source = playing


def test_a_taken_port_moves_to_the_next_free_one(shared_viewer: ViewerUnderTest) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        viewer = Viewer(shared_viewer.node, shared_viewer.controls, port=port)
        try:
            assert viewer.url.startswith("http://127.0.0.1:")
            assert int(viewer.url.rsplit(":", 1)[1]) > port
        finally:
            viewer.close()


# --- in a browser


@pytest.fixture
def page(browser, under_test: ViewerUnderTest, tmp_path: Path):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True)
    page = context.new_page()
    page.goto(under_test.viewer.url)
    page.get_by_text("Visual odometry").wait_for()
    yield page
    page.screenshot(path=str(tmp_path / "page.png"))
    context.close()


def open_tab(page, name: str) -> None:  # type: ignore[no-untyped-def]
    page.get_by_role("tab", name=name).click()


def test_the_page_shows_status_and_console(page, under_test: ViewerUnderTest) -> None:  # type: ignore[no-untyped-def]
    from playwright.sync_api import expect

    expect(page.get_by_text("Frames sent 42 of 100")).to_be_visible(timeout=10_000)
    expect(page.get_by_text("Student code running")).to_be_visible()
    with under_test.controls.lock:
        under_test.controls.student = StudentStatus("crashed", 1, "/tmp/exercise.py")
    expect(page.get_by_text("crashed (exit code 1)").first).to_be_visible(timeout=10_000)
    under_test.controls.print("Traceback (most recent call last):")
    under_test.controls.print('  File "exercise.py", line 3, in <module>')
    open_tab(page, "Console")
    expect(page.locator(".visual-odom-console")).to_contain_text("line 3, in <module>", timeout=10_000)


def test_bad_uploads_are_refused_in_the_page(page, under_test: ViewerUnderTest, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from playwright.sync_api import expect

    open_tab(page, "Controls")
    cases = [
        ("notes.txt", b"not a video", "is not a video this page takes"),
        ("huge.mkv", bytes(UPLOAD_LIMIT + 1), "over the 64 kB limit"),
        ("broken.mp4", b"\x00\x00\x00\x18ftypmp42" + bytes(512), "holds no frames OpenCV can decode"),
    ]
    for name, content, message in cases:
        path = tmp_path / name
        path.write_bytes(content)
        with page.expect_file_chooser() as chooser:
            page.get_by_role("button", name="Upload video").click()
        chooser.value.set_files(str(path))
        expect(page.get_by_text(message)).to_be_visible(timeout=10_000)
        # one message per upload: viser's own "uploaded successfully" toast does not show beside it
        shown_toasts = page.evaluate(
            """() => Array.from(document.querySelectorAll('.mantine-Notification-root'))
                .filter(e => e.textContent.includes('uploaded successfully') && e.offsetParent !== null)
                       .length"""
        )
        assert shown_toasts == 0
    assert under_test.controls.source_status().name == "bag kitti00"  # the old source plays on
    assert under_test.viewer.page_state().uploads_kept == []  # refused files are gone


def test_controls_reach_the_runtime(page, under_test: ViewerUnderTest) -> None:  # type: ignore[no-untyped-def]
    controls = under_test.controls
    open_tab(page, "Controls")
    page.get_by_role("button", name="Pause").click()
    controls.wait_for_call("pause")
    page.get_by_role("button", name="Run from start").click()
    controls.wait_for_call("run_from_start")
    page.get_by_role("button", name="Rewind source only").click()
    controls.wait_for_call("restart_source")
    page.get_by_role("button", name="Restart student only").click()
    controls.wait_for_call("restart_student")
    page.get_by_role("checkbox", name="Lockstep").click()
    assert controls.wait_for_call("set_lockstep") is True
    page.get_by_text("Loop", exact=True).click()
    assert controls.wait_for_call("set_loop") is True


def test_switching_source_resetting_and_aligning_from_the_page(  # type: ignore[no-untyped-def]
    page, bus: Bus, under_test: ViewerUnderTest
) -> None:
    from playwright.sync_api import expect

    viewer, controls = under_test.viewer, under_test.controls
    truth = kitti_truth(20)
    publish_run(bus, viewer, truth, 0.5 * truth, start_ns=T0 + 500 * SEC)
    open_tab(page, "Controls")
    page.get_by_text("Align estimate", exact=True).click()
    wait_for(
        lambda: (
            (state := viewer.page_state()).alignment_shown
            and state.estimate_drawn_scale == pytest.approx(2.0)
        ),
        what="the estimate drawn through the fit (scale 2)",
    )
    page.get_by_text("Align estimate", exact=True).click()
    wait_for(lambda: viewer.page_state().estimate_drawn_scale == 1.0, what="the estimate drawn as published")
    page.get_by_role("button", name="Reset trajectories").click()
    wait_for(lambda: viewer.trajectory_counts() == (0, 0), what="empty trajectories")
    wait_for(lambda: viewer.page_state().ground_truth_chunks == 0, what="an empty scene")
    publish_run(bus, viewer, truth[:3], truth[:3], start_ns=T0 + 600 * SEC)
    with controls.lock:
        controls.sources.append("bag other")
    page.get_by_label("Source").click()
    page.get_by_role("option", name="bag other").click()
    assert controls.wait_for_call("switch_source") == "bag other"
    expect(page.get_by_text("Playing bag other.")).to_be_visible(timeout=10_000)
    wait_for(lambda: viewer.trajectory_counts() == (0, 0), what="trajectories cleared by the switch")
    with controls.lock:
        controls.source = controls.source._replace(name="bag kitti00")  # as the other tests expect


def test_a_bad_image_shows_why_on_its_panel(bus: Bus, under_test: ViewerUnderTest) -> None:
    from visual_odom.bagtools._typestore import TYPESTORE

    types = TYPESTORE.types
    msg = types["sensor_msgs/msg/Image"](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="x"
        ),
        height=2,
        width=2,
        encoding="32FC1",
        is_bigendian=0,
        step=8,
        data=np.zeros(16, dtype=np.uint8),
    )
    bus.debug.publish(bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Image")))
    wait_for(
        lambda: "32FC1" in (under_test.viewer.page_state().image_errors["debug"] or ""),
        what="the decoding error",
    )


def test_a_tab_opened_later_gets_the_whole_trajectory_and_can_download_it(  # type: ignore[no-untyped-def]
    browser, bus: Bus, under_test: ViewerUnderTest, tmp_path: Path
) -> None:
    viewer = under_test.viewer
    truth = kitti_truth(100)
    publish_run(bus, viewer, truth, truth + 0.5, start_ns=T0 + 400 * SEC)
    publish_run(bus, viewer, truth * 1.01, truth + 0.5, start_ns=T0 + 410 * SEC, already=100)  # 2 chunks
    wait_for(lambda: viewer.page_state().ground_truth_chunks == 2, what="the scene to draw them")
    context = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True)
    late = context.new_page()
    late.goto(viewer.url)
    late.get_by_text("Visual odometry").wait_for()
    with late.expect_download() as download:
        open_tab(late, "Controls")
        late.get_by_role("button", name="Estimate", exact=True).click()
    lines = Path(download.value.path()).read_text().splitlines()
    assert len(lines) == 200
    stamp, x, y, z, qx, qy, qz, qw = map(float, lines[-1].split())
    assert stamp == pytest.approx((T0 + 410 * SEC + 99 * SEC // 10) / SEC)
    np.testing.assert_allclose([x, y, z], truth[-1] + 0.5, atol=1e-6)
    assert (qx, qy, qz, qw) == (0.0, 0.0, 0.0, 1.0)
    # What this tab received, from the scene-tree shim viser's client keeps for browser tests.
    received = late.evaluate(
        """() => Object.fromEntries(Object.entries(window.__viserSceneTree.getState())
              .filter(([name, node]) => name.includes('/chunk_'))
              .map(([name, node]) => [name, node.message.props.points.length / 6]))"""
    )
    late.screenshot(path=str(tmp_path / "late_tab.png"))
    for line in ("ground_truth", "estimate"):
        chunks = {name: n for name, n in received.items() if name.startswith(f"/world/{line}/")}
        assert sorted(chunks) == [f"/world/{line}/chunk_00000", f"/world/{line}/chunk_00001"]
        assert sum(chunks.values()) == 199  # every segment of the 200-point runs
    context.close()


def _forward(wxyz: np.ndarray) -> np.ndarray:
    """Viewing direction of a viser camera (its optical +z) in the display frame."""
    import viser.transforms as vtf

    forward: np.ndarray = vtf.SO3(np.asarray(wxyz)).apply(np.array([0.0, 0.0, 1.0]))
    return forward


def _browser_camera_after(viewer: Viewer, clicked: float) -> CameraView:
    """The tab's camera once the page has reported it back after our change (the setter stamps
    the server's copy at once; the browser's own report comes after it)."""
    first: list[float] = []

    def reported_again() -> bool:
        cameras = viewer.page_state().cameras
        if len(cameras) != 1 or cameras[0].reported <= clicked:
            return False
        if not first:
            first.append(cameras[0].reported)
        return cameras[0].reported != first[0]

    wait_for(reported_again, what="the page's camera after the click")
    return viewer.page_state().cameras[0]


def test_fit_all_and_top_view_put_every_trajectory_point_in_the_viewport(  # type: ignore[no-untyped-def]
    page, bus: Bus, under_test: ViewerUnderTest
) -> None:
    from playwright.sync_api import expect

    viewer = under_test.viewer
    truth = kitti_truth(100)
    estimate = truth * [1.3, 1.0, 1.3] + [4.0, 0.0, -6.0]  # drifting off to one side
    publish_run(bus, viewer, truth, estimate, start_ns=T0 + 400 * SEC)
    wait_for(lambda: len(viewer.page_state().drawn_points) == 200, what="both trajectories drawn")
    wait_for(lambda: len(viewer.page_state().cameras) == 1, what="the tab's camera")
    expect(page.locator('[data-legend="ground_truth"]')).to_contain_text("Ground truth")
    expect(page.locator('[data-legend="estimate"]')).to_contain_text("Estimate")
    assert viewer.page_state().legend[:2] == [
        "Ground truth (frustum: current camera)",
        "Estimate (dot: current position)",
    ]
    for button in ("Fit all", "Top view"):
        clicked = time.time()
        page.get_by_role("button", name=button).click()
        camera = _browser_camera_after(viewer, clicked)
        state = viewer.page_state()
        assert not state.follow  # following would move the scene out of the frame again
        inside = in_view(state.drawn_points, camera.position, camera.wxyz, camera.fov_y, camera.aspect)
        assert inside.all(), f"{button}: {int((~inside).sum())} points outside the viewport"
        if button == "Top view":
            assert _forward(camera.wxyz)[2] < -0.99  # looking down the display z
        page.screenshot(path=str(SCREENSHOTS / f"{button.lower().replace(' ', '_')}.png"))
