"""The HAL (WebGUI, Frequency) in a real student process, and its input checks."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import Image
from std_msgs.msg import Float32

from conftest import run_cli, start_cli, stop_cli, wait_until
from visual_odom.bus import topics
from visual_odom.hal import SHOWN_PIXELS, as_display_image, as_point, fit_pixels
from visual_odom.types import ns_to_stamp, stamp_to_ns


def test_display_images_accept_gray_bgr_and_unit_floats() -> None:
    gray = np.zeros((4, 5), np.uint8)
    assert as_display_image(gray) is gray
    assert as_display_image(np.zeros((4, 5, 3), np.uint8)).shape == (4, 5, 3)
    assert as_display_image(np.zeros((4, 5, 1), np.uint8)).shape == (4, 5)
    floats = as_display_image(np.full((4, 5), 0.5, np.float32))
    assert floats.dtype == np.uint8 and floats[0, 0] == 128


def test_huge_debug_images_are_scaled_down_before_they_go_on_the_bus() -> None:
    huge = np.zeros((8000, 8000, 3), np.uint8)
    shown = fit_pixels(huge, SHOWN_PIXELS)
    assert shown.shape[0] * shown.shape[1] <= SHOWN_PIXELS and shown.shape[0] == shown.shape[1]
    small = np.zeros((376, 1241), np.uint8)
    assert fit_pixels(small, SHOWN_PIXELS) is small


@pytest.mark.parametrize(
    ("image", "error", "match"),
    [
        ([[0, 1]], TypeError, "numpy array"),
        (np.zeros((4, 5, 4), np.uint8), ValueError, "shape"),
        (np.zeros((0, 5), np.uint8), ValueError, "empty"),
        (np.full((4, 5), 2.0), ValueError, r"\[0, 1\]"),
        (np.full((4, 5), np.nan), ValueError, r"\[0, 1\]"),
        (np.zeros((4, 5), np.int16), TypeError, "int16"),
    ],
)
def test_show_image_rejects_what_it_cannot_show(image: object, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        as_display_image(image)


@pytest.mark.parametrize(
    ("point", "match"),
    [
        ([1, 2], "exactly 3"),
        ([1, 2, 3, 4], "exactly 3"),
        ([1, float("nan"), 3], "non-finite"),
        (["a", 1, 2], "numbers"),
    ],
)
def test_estimated_point_must_be_three_finite_numbers(point: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        as_point(point)
    assert as_point(np.array([1, 2, 3])) == (1.0, 2.0, 3.0)


VIDEO_STUDENT = """
import numpy as np, WebGUI, Frequency
last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        assert WebGUI.getGT() is None  # video: no ground truth
        try:
            WebGUI.showImage("not an image")
        except TypeError as err:
            print("refused:", err)
        WebGUI.showImage(image[:, :, 0].astype(np.float32) / 255.0)
        WebGUI.showEstimatedPoint([last, 0, 0])
    Frequency.tick(200)
"""


@pytest.mark.slow
def test_debug_images_and_loop_rate_reach_the_bus(video_file: Path, tmp_path: Path, ros_node) -> None:  # type: ignore[no-untyped-def]
    debug: list[Image] = []
    rates: list[float] = []
    ros_node.create_subscription(Image, topics.IMAGE_DEBUG.name, debug.append, topics.IMAGE_DEBUG.qos)
    ros_node.create_subscription(
        Float32, topics.LOOP_RATE.name, lambda m: rates.append(m.data), topics.LOOP_RATE.qos
    )
    student = tmp_path / "student.py"
    student.write_text(VIDEO_STUDENT)
    # paced (4 s), so that our reader has matched the student's writers well before the end
    result = run_cli(
        "run", student, "--video", video_file, "--rate", "1", "--no-gui", "--out", tmp_path / "out"
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "refused: showImage takes a numpy array" in result.stdout
    estimated = np.loadtxt(tmp_path / "out" / "estimated.tum")
    frame_stamps = {round(s * 1e9) for s in estimated[:, 0]}
    last_stamp = round(39 / 10 * 1e9)
    stamps = lambda: {stamp_to_ns(m.header.stamp.sec, m.header.stamp.nanosec) for m in debug}  # noqa: E731
    assert wait_until(lambda: last_stamp in stamps(), timeout=10)  # RELIABLE: the newest always arrives
    assert stamps() <= frame_stamps  # stamped with the frame they show
    assert {m.encoding for m in debug} == {"mono8"}
    assert (debug[0].width, debug[0].height) == (topics.DEBUG_IMAGE_WIDTH, 194)  # 1240×376, scaled
    assert rates and 20 < np.median(rates) <= 210
    assert len(rates) < 100  # one per LOOP_RATE_PERIOD_S, not one per tick (800 over the 4 s)


ENCODINGS = {
    "mono8": (1, np.uint8),
    "rgb8": (3, np.uint8),
    "bgra8": (4, np.uint8),
    "mono16": (1, np.uint16),
    "8UC3": (3, np.uint8),
}

LIVE_STUDENT = """
import WebGUI
last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        WebGUI.showEstimatedPoint(image.reshape(-1, 3).mean(axis=0).tolist())  # mean B, G, R
"""


def _image(encoding: str, stamp_ns: int, value: int) -> Image:
    channels, dtype = ENCODINGS.get(encoding, (2, np.uint8))
    pixels = np.zeros((6, 8, channels), dtype)
    for c in range(channels):
        pixels[:, :, c] = (value + 10 * c) * (256 if dtype == np.uint16 else 1)
    msg = Image(height=6, width=8, encoding=encoding, step=8 * channels * pixels.itemsize + 4)
    rows = np.zeros((6, msg.step), np.uint8)
    rows[:, : 8 * channels * pixels.itemsize] = pixels.reshape(6, -1).view(np.uint8)
    msg.data = rows.tobytes()
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns_to_stamp(stamp_ns)
    return msg


@pytest.mark.slow
def test_live_input_decodes_every_encoding_and_skips_bad_ones(tmp_path: Path, ros_node) -> None:  # type: ignore[no-untyped-def]
    estimates: dict[int, tuple[float, float, float]] = {}
    arrived = threading.Condition()

    def on_estimate(msg: PointStamped) -> None:
        with arrived:
            estimates[stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)] = (
                msg.point.x,
                msg.point.y,
                msg.point.z,
            )
            arrived.notify_all()

    ros_node.create_subscription(
        PointStamped, topics.ESTIMATED_POINT.name, on_estimate, topics.ESTIMATED_POINT.qos
    )
    publisher = ros_node.create_publisher(
        Image, topics.KITTI_IMAGE.name, 10
    )  # RELIABLE, into a BEST_EFFORT reader
    student = tmp_path / "live.py"
    student.write_text(LIVE_STUDENT)
    runner = start_cli("run", student, "--live", "--no-gui")
    try:
        assert wait_until(
            lambda: (
                publisher.get_subscription_count() > 0
                and ros_node.count_subscribers(topics.IMAGE_RAW.name) > 0
            ),
            30,
        )
        # Two undecodable frames after the link is up both ways, each followed by a good frame
        # whose estimate says the bad one before it was taken (one writer's messages stay in order).
        sequence = [*ENCODINGS, "yuv422", "mono8", "yuv422", "rgb8"]
        for k, encoding in enumerate(sequence):
            stamp = 1_000_000_000 * (k + 1)
            message = _image(encoding, stamp, value=40 + k)
            if encoding == "yuv422":
                publisher.publish(message)
                continue
            for _ in range(30):  # the runtime reads BEST_EFFORT: resend until it answers
                publisher.publish(message)
                with arrived:
                    if arrived.wait_for(lambda: stamp in estimates, timeout=0.5):
                        break
            assert stamp in estimates, encoding
            b, g, r = estimates[stamp]
            base = 40 + k
            if ENCODINGS[encoding][0] == 1:
                assert (b, g, r) == (base, base, base), encoding
            elif encoding == "rgb8":
                assert (b, g, r) == (base + 20, base + 10, base), encoding
            else:  # bgr order (bgra8, 8UC3)
                assert (b, g, r) == (base, base + 10, base + 20), encoding
    finally:
        code, _, err = stop_cli(runner)
    assert code == 130
    assert err.count("yuv422") == 1 and "skipping frames" in err  # one clear error per topic
