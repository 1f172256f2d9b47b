"""The timeline, hints, console and demo with the real CLI in a child process, driven from chromium.

One ``visual-odom run STUDENT --bag BAG --lockstep`` for the module: a HAL student that echoes
the ground truth as its estimate, 30 m off from frame ``JUMP_AT`` on; it holds its first estimate
until the test says go (a file), so in lockstep the run waits at frame 1 for the page to pause
it. The tests run in order on that session: step, jump hint, timeline, step keys, console. The demo is in
``test_demo_browser.py``: it would be refused beside this module's runtime on the same domain.
Screenshots go to ``build/screenshots/``.
"""

from __future__ import annotations

import base64
import re
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from playwright.sync_api import expect
from test_viewer_browser import PANEL_IMAGES, TIMEOUT_MS, image_sources

from conftest import KITTI_FIXTURE, Cli, free_port
from visual_odom.bagtools import kitti_to_bag
from visual_odom.viewer._images import display_bgr

BAG_FRAMES = 60
JUMP_AT = 12
LONG_NUMBER = "0.000123456789012345678901234567890"
NEW_INPUT_IMAGE = (
    "([css, before]) => { const now = document.querySelectorAll(css)[0]; return now && now.src !== before; }"
)
SCREENSHOTS = KITTI_FIXTURE.parents[1] / "build" / "screenshots"
SCREENSHOTS.mkdir(parents=True, exist_ok=True)
STUDENT = """
import os
import time

import Frequency
import WebGUI

last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        x, y, z = WebGUI.getGT()
        while not os.path.exists({go!r}):
            time.sleep(0.05)
        if last >= {jump_at}:
            x += 30.0  # the bug the hint should point at
        print(f"frame {{last}}: estimate {{x:.3f}} {{y:.3f}} {{z:.3f}} residual {long_number}")
        WebGUI.showImage(image)
        WebGUI.showEstimatedPoint([x, y, z])
        time.sleep(0.05)
    Frequency.tick()
"""


class Session(NamedTuple):
    cli: Cli
    url: str
    go: Path
    """The student estimates once this file exists."""


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    work = tmp_path_factory.mktemp("timeline")
    bag = kitti_to_bag(KITTI_FIXTURE, work / "bag", frames=BAG_FRAMES)
    student, go = work / "jumpy.py", work / "go"
    student.write_text(STUDENT.format(go=str(go), jump_at=JUMP_AT, long_number=LONG_NUMBER))
    cli = Cli("run", student, "--bag", bag, "--lockstep", "--port", free_port())
    try:
        yield Session(cli, cli.url(), go)
    finally:
        code = cli.stop()
        assert code in (0, 130, -15), "".join(cli.output)
        assert not any("viewer refresh failed" in line for line in cli.output), "".join(cli.output)


@pytest.fixture(scope="module")
def page(browser, session: Session):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(session.url)
    page.get_by_text("Visual odometry").wait_for()
    dismiss_software_webgl_notice(page)
    yield page
    context.close()


def dismiss_software_webgl_notice(page) -> None:  # type: ignore[no-untyped-def]
    """Close viser's "Software WebGL rendering detected" notice: these screenshots go into the
    README, where it would read as a problem of the student's machine. It shows only without a
    GPU, within a few seconds of the page load, so a page with a GPU waits 5 s for nothing."""
    notice = page.get_by_role("alert").filter(has_text="Software WebGL rendering detected")
    try:
        notice.wait_for(timeout=5_000)
    except PlaywrightTimeout:
        return
    notice.get_by_role("button").first.click()
    expect(notice).to_have_count(0)


def status_frame(page) -> int:  # type: ignore[no-untyped-def]
    match = re.search(r"Frames sent (\d+) of \d+", page.locator("body").inner_text())
    assert match is not None
    return int(match.group(1))


def frames_paired(page) -> int:  # type: ignore[no-untyped-def]
    match = re.search(r"ATE RMSE .* · (\d+) frames", page.locator("body").inner_text())
    return int(match.group(1)) if match else 0


def click(page, name: str) -> None:  # type: ignore[no-untyped-def]
    page.get_by_role("button", name=name, exact=True).click()


def test_a_step_in_lockstep_advances_the_source_by_exactly_one_frame(  # type: ignore[no-untyped-def]
    page, session: Session
) -> None:
    expect(page.get_by_text("Frames sent 1 of 60")).to_be_visible()  # held: no estimate for frame 0 yet
    click(page, "Pause")
    expect(page.get_by_text(re.compile(r"· paused \("))).to_be_visible()
    session.go.touch()
    shown = 1
    expect(page.get_by_text(re.compile(r"ATE RMSE .* · 1 frames"))).to_be_visible()  # frame 0's estimate came
    page.wait_for_timeout(1000)  # lockstep would send frame 1 now: paused, it must not
    assert status_frame(page) == shown
    for step in (1, 2):
        click(page, "▶")
        expect(page.get_by_text(f"Frames sent {shown + step} of 60")).to_be_visible()
        expect(page.get_by_text(re.compile(rf"ATE RMSE .* · {shown + step} frames"))).to_be_visible()
        # The estimate is in, so lockstep would let the next frame go: being paused, it must not.
        page.wait_for_timeout(1000)
        assert status_frame(page) == shown + step
        assert frames_paired(page) == shown + step


def test_a_jump_of_the_estimate_is_named_with_its_frame(page, session: Session) -> None:  # type: ignore[no-untyped-def]
    session.go.touch()  # done by the first test; again for a rerun, which gets a new session
    click(page, "Play")
    hint = page.get_by_text(f"Frame {JUMP_AT}: the estimate jumped 30.0 m")
    expect(hint).to_be_visible()
    hint.scroll_into_view_if_needed()  # below the plot: the screenshot shows the hint itself
    page.screenshot(path=str(SCREENSHOTS / "jump_hint.png"))


def _shown_input(page) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The Input panel's image as the page shows it (gray)."""
    url = page.evaluate(
        """(css) => { const img = document.querySelectorAll(css)[0];
                      const canvas = document.createElement('canvas');
                      canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
                      canvas.getContext('2d').drawImage(img, 0, 0);
                      return canvas.toDataURL('image/png'); }""",
        PANEL_IMAGES,
    )
    data = np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8)
    return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)


def test_the_timeline_shows_frame_k_as_the_bag_has_it(page, session: Session) -> None:  # type: ignore[no-untyped-def]
    session.go.touch()  # as above: a rerun's new session waits for it
    page.wait_for_function(
        f"() => /Frames sent {BAG_FRAMES} of 60/.test(document.body.innerText)", timeout=60_000
    )
    k = 7
    before = image_sources(page)
    box = page.locator("xpath=//*[normalize-space(text())='Frame']/following::input[not(@type='hidden')][1]")
    box.fill(str(k))
    box.press("Enter")
    expect(
        page.get_by_text(f"Viewing frame {k} (newest {BAG_FRAMES - 1}) · position error 0.000 m")
    ).to_be_visible()
    page.wait_for_function(
        NEW_INPUT_IMAGE,
        arg=[PANEL_IMAGES, before[0]],
    )
    expect(page.locator('[data-legend="frame_marker"]')).to_be_visible()
    shown = _shown_input(page).astype(np.float32)
    differences = []
    for j in range(BAG_FRAMES):
        frame = cv2.imread(str(KITTI_FIXTURE / "image_0" / f"{j:06d}.png"), cv2.IMREAD_GRAYSCALE)
        small = display_bgr(frame)
        assert small.shape == shown.shape
        differences.append(float(np.mean(np.abs(small.astype(np.float32) - shown))))
    assert int(np.argmin(differences)) == k
    assert differences[k] < 6.0  # read again from the bag, then viser's JPEG, nothing more
    page.mouse.move(300, 600)  # no tooltip over the plot
    page.screenshot(path=str(SCREENSHOTS / "timeline.png"))


def test_arrow_keys_and_p_n_step_the_timeline(page) -> None:  # type: ignore[no-untyped-def]
    """After the last test: paused, viewing frame 7."""
    page.mouse.click(300, 600)  # the scene has the focus, not the frame box (keys there edit it)
    for key, frame in (("ArrowLeft", 6), ("N", 7), ("ArrowRight", 8), ("P", 7)):
        page.keyboard.press(key)
        expect(page.get_by_text(f"Viewing frame {frame} (newest {BAG_FRAMES - 1})")).to_be_visible()


def test_the_console_reads_with_time_frame_and_run_rules(page, session: Session) -> None:  # type: ignore[no-untyped-def]
    session.go.touch()  # as above: a rerun's new session waits for it
    page.get_by_role("tab", name="Console").click()
    console = page.locator(".visual-odom-console")
    expect(console).to_contain_text("── ")
    expect(console).to_contain_text("run 1 · bag bag")
    expect(console).to_contain_text(re.compile(r"\d\d:\d\d:\d\d +f\d+ frame 20: estimate"))
    # a long number stays whole: the box scrolls sideways instead of breaking it
    token = page.get_by_text(LONG_NUMBER).first
    assert token.evaluate("e => getComputedStyle(e).wordBreak") == "normal"
    console.scroll_into_view_if_needed()
    page.screenshot(path=str(SCREENSHOTS / "console.png"))
    click(page, "Clear console")
    expect(console).to_contain_text("no output from the student code yet")
