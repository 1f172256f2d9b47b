"""The viewer against a rogue node and a hostile upload: ``visual-odom serve`` in a child process,
the rogue in this one (real rclpy), the page in chromium. The figures (RSS of the serving process)
are printed; run with ``-s`` to see them.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from playwright.sync_api import expect

from conftest import wait_until
from visual_odom.bagtools._typestore import TYPESTORE
from visual_odom.bus import topics
from visual_odom.bus.images import encode_image
from visual_odom.types import ns_to_stamp

MB = 2**20
URL_LINE = re.compile(r"visual-odom viewer: (http://\S+)")


class Served:
    """``visual-odom serve ARGS`` in a child process; its output drained by a thread."""

    def __init__(self, *args: object) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "visual_odom.cli", "serve", *map(str, args), "--port", "0"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=os.environ.copy(),
        )
        self.output: list[str] = []
        self._url = threading.Event()
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.output.append(line)
            if URL_LINE.search(line):
                self._url.set()

    def url(self) -> str:
        assert self._url.wait(60), "".join(self.output)
        return next(m.group(1) for line in self.output if (m := URL_LINE.search(line)))

    def memory_mb(self) -> tuple[float, float]:
        """(VmRSS, VmHWM: the peak) of the serving process, MB."""
        status = Path(f"/proc/{self.process.pid}/status").read_text()
        value = {k: int(re.search(rf"{k}:\s+(\d+) kB", status).group(1)) / 1024 for k in ("VmRSS", "VmHWM")}  # type: ignore[union-attr]
        return value["VmRSS"], value["VmHWM"]

    def stop(self) -> int:
        self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


@pytest.fixture
def served(kitti_bag: Path) -> Iterator[Served]:
    server = Served("--bag", kitti_bag, "--loop", "--rate", "2")
    server.url()
    yield server
    code = server.stop()
    assert code in (0, 130), "".join(server.output)


def _point(stamp_ns: int, xyz: tuple[float, float, float]) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(stamp_ns)
    msg.header.frame_id = topics.WORLD_FRAME_ID
    msg.point.x, msg.point.y, msg.point.z = xyz
    return msg


def _malformed_image(k: int) -> bytes:
    types = TYPESTORE.types
    msg = types["sensor_msgs/msg/Image"](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="x"
        ),
        height=100 + k,  # a different size each time: still one log line
        width=100,
        encoding="rgb8",
        is_bigendian=0,
        step=300,
        data=np.zeros(16, dtype=np.uint8),
    )
    return bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Image"))


def test_a_rogue_node_cannot_poison_the_page_or_grow_the_runtime(  # type: ignore[no-untyped-def]
    browser, served: Served, ros_node, tmp_path: Path
) -> None:
    truth_stamps: list[int] = []
    lock = threading.Lock()

    def on_truth(msg) -> None:  # type: ignore[no-untyped-def]
        with lock:
            truth_stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)

    ros_node.create_subscription(topics.GT_POSE.msg_type, topics.GT_POSE.name, on_truth, topics.GT_POSE.qos)
    estimates = topics.ESTIMATED_POINT.publisher(ros_node)
    debug = topics.IMAGE_DEBUG.publisher(ros_node)
    assert wait_until(lambda: estimates.get_subscription_count() >= 1 and debug.get_subscription_count() >= 1)
    assert wait_until(lambda: len(truth_stamps) >= 5)
    rss_before, peak_before = served.memory_mb()

    for k in range(50):  # malformed debug images: one line in the log, not 50
        debug.publish(_malformed_image(k))
    giant = encode_image(np.zeros((8000, 8000, 3), np.uint8), 1, topics.CAMERA_FRAME_ID)
    for _ in range(3):  # 192 MB each
        debug.publish(giant)
    del giant
    stop = threading.Event()

    def rogue_estimates() -> None:  # honest ones (at the truth's stamps), NaN ones, stale ones
        while not stop.wait(0.02):
            with lock:
                stamp, oldest = truth_stamps[-1], truth_stamps[0]
            estimates.publish(_point(stamp, (1.0, 2.0, 3.0)))
            estimates.publish(_point(stamp, (math.nan, 0.0, math.inf)))
            estimates.publish(_point(oldest, (5.0, 5.0, 5.0)))  # a stale stamp must not wipe the estimate

    rogue = threading.Thread(target=rogue_estimates, daemon=True)
    rogue.start()
    try:
        _check_served_page(browser, served, debug, estimates, tmp_path, rss_before, peak_before)
    finally:
        stop.set()
        rogue.join(timeout=5)


def _check_served_page(browser, served, debug, estimates, tmp_path, rss_before, peak_before) -> None:  # type: ignore[no-untyped-def]
    assert debug.wait_for_all_acked(rclpy_duration(30.0))
    assert wait_until(
        lambda: "over the 16 MP limit" in "".join(served.output) and "non-finite" in "".join(served.output)
    )
    # The last giant image may still be on its way through the middleware: its memory must go.
    wait_until(lambda: served.memory_mb()[0] - rss_before < 100, timeout=30)
    rss_after, peak_after = served.memory_mb()
    print(
        f"\nrogue node: serve RSS {rss_before:.0f} -> {rss_after:.0f} MB, "
        f"peak {peak_before:.0f} -> {peak_after:.0f} MB"
    )
    log = "".join(served.output)
    assert log.count("image panel:") <= 2, log  # the malformed kind once, the size limit once
    assert log.count("non-finite") == 1, log
    # 3 × 192 MB went by: one at a time, in at most three copies (the middleware's reassembly,
    # rmw's serialized message, rclpy's bytes); before, the peak grew by 950 MB and 580 MB stayed.
    assert peak_after - peak_before < 800
    assert rss_after - rss_before < 100  # and nothing is kept of them

    errors: list[str] = []
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
    page.goto(served.url())
    expect(page.get_by_text(re.compile(r"ATE RMSE \d+\.\d+ m"))).to_be_visible(timeout=20_000)
    page.get_by_text(re.compile(r"Position error \d+\.\d+ m")).wait_for()
    body = page.inner_text("body")
    page.screenshot(path=str(tmp_path / "rogue.png"))
    context.close()
    assert "nan" not in body.lower(), body
    assert not [e for e in errors if "NaN" in e], errors


def rclpy_duration(seconds: float):  # type: ignore[no-untyped-def]
    from rclpy.duration import Duration

    return Duration(seconds=seconds)


@pytest.fixture
def served_live() -> Iterator[Served]:
    """Serving live topics: nothing read from disk, so what the process reads is the upload."""
    server = Served("--live")
    server.url()
    yield server
    code = server.stop()
    assert code in (0, 130), "".join(server.output)


def test_an_upload_over_the_limit_is_refused_at_its_start(
    browser, served_live: Served, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    served = served_live
    big = tmp_path / "big <img src=x onerror=alert(1)> <b>clip.mp4"
    with big.open("wb") as out:
        out.truncate(600 * MB)  # sparse: 600 MB as the browser reads it
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.goto(served.url())
    page.get_by_text("Visual odometry").wait_for()
    rss_before, peak_before = served.memory_mb()
    page.get_by_role("tab", name="Controls").click()
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="Upload video").click()
    chooser.value.set_files(str(big))
    expect(page.get_by_text(re.compile(r"is 600 MB, over the 512 MB limit"))).to_be_visible(timeout=20_000)
    # The browser sends every part regardless; the server reads and drops them.
    assert wait_until(lambda: "were dropped as they came" in "".join(served.output), timeout=180)
    page.wait_for_timeout(500)
    rss_after, peak_after = served.memory_mb()
    message = page.get_by_text(re.compile(r"over the 512 MB limit")).inner_text()
    page.screenshot(path=str(tmp_path / "upload.png"))
    context.close()
    print(
        f"\nupload of 600 MB: serve RSS {rss_before:.0f} -> {rss_after:.0f} MB, "
        f"peak {peak_before:.0f} -> {peak_after:.0f} MB"
    )
    assert "<img src=x onerror=alert(1)> <b>clip" in message  # shown as text, not markup
    assert peak_after - peak_before < 100
    assert not list(Path("/tmp").glob("visual-odom-uploads-*/big*"))
