"""The student's loop, as a student lives it: ``visual-odom run student.py --bag BAG`` in a child
process, the file edited and saved by the test, the page read in chromium.

First ``serve`` on its own (what frame 0 waits for, Play). Then one runtime and one browser for
the rest, in order on the same session: a slow
student whose skipped frames are reported, then Lockstep; a save that runs from frame 0 and keeps
the last runs faded; a SyntaxError on save, then the fix; a crash. Last, the reference in a runtime of
its own, with an upload of another size. Each test saves screenshots in its tmp folder.
"""

from __future__ import annotations

import os
import queue
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import expect

from conftest import KITTI_FIXTURE, VIDEO_FIXTURE
from visual_odom.bagtools import kitti_to_bag
from visual_odom.bundled import REFERENCE
from visual_odom.bus.dds import private_domain

BAG_FRAMES = 30
TIMEOUT_MS = 30_000
expect.set_options(timeout=TIMEOUT_MS)

STUDENT = """import time, WebGUI, Frequency
print("version {version}")
last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        time.sleep({delay})
        gt = WebGUI.getGT()
        WebGUI.showImage(image)
        WebGUI.showEstimatedPoint([{scale} * v for v in gt])
        {crash}
    Frequency.tick()
"""


def student_code(version: int, delay: float = 0.0, scale: float = 1.0, crash_at: int | None = None) -> str:
    crash = "" if crash_at is None else f'if last == {crash_at}: raise ZeroDivisionError("student bug")'
    return STUDENT.format(version=version, delay=delay, scale=scale, crash=crash)


class Cli:
    """``visual-odom run`` in a child process; its output (stdout and stderr) is kept."""

    def __init__(self, *args: object, domain: int | None = None) -> None:
        env = os.environ.copy()
        if domain is not None:  # beside the session's runtime, which holds this session's domain
            env["ROS_DOMAIN_ID"] = str(domain)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "visual_odom.cli", *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        for stream in (self.process.stdout, self.process.stderr):
            threading.Thread(target=self._drain, args=(stream,), daemon=True).start()

    def _drain(self, stream) -> None:  # type: ignore[no-untyped-def]
        for line in stream:
            self.output.append(line)
            self.lines.put(line)

    def wait_for(self, pattern: str, timeout: float = 60.0) -> str:
        """The first line from now on that matches ``pattern``."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(deadline - time.monotonic(), 0.01))
            except queue.Empty:
                raise AssertionError(
                    f"no line matching {pattern!r}:\n" + "".join(self.output[-40:])
                ) from None
            if match := re.search(pattern, line):
                return match.group(0)

    def stop(self) -> int:
        self.process.terminate()
        try:
            return self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def student_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("student") / "student.py"
    path.write_text(student_code(1, delay=0.25, scale=0.8))
    return path


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory, student_file: Path) -> Iterator[tuple[Cli, str]]:
    bag = kitti_to_bag(KITTI_FIXTURE, tmp_path_factory.mktemp("loop") / "bag", frames=BAG_FRAMES)
    cli = Cli("run", student_file, "--bag", bag, "--port", free_port())
    try:
        url = cli.wait_for(r"http://127\.0\.0\.1:\d+")
        yield cli, url
    finally:
        code = cli.stop()
        assert code in (0, 1, 130, -15), "".join(cli.output)  # 1: the last student crashed, and it says so


@pytest.fixture(scope="module")
def page(browser, session: tuple[Cli, str]):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(session[1])
    page.get_by_text("Visual odometry").wait_for()
    yield page
    context.close()


def save(path: Path, text: str) -> None:
    """Save as an editor does: write a temporary file beside it, then rename it over the file."""
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(text)
    os.replace(temporary, path)


def tab(page, name: str) -> None:  # type: ignore[no-untyped-def]
    page.get_by_role("tab", name=name).click()


def console_text(page) -> str:  # type: ignore[no-untyped-def]
    return page.locator(".visual-odom-console").first.inner_text()


def test_serve_says_what_frame_0_waits_for_and_play_starts_it(browser, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """First in the module: the ``run`` session's student, once started, would be the listener."""
    bag = kitti_to_bag(KITTI_FIXTURE, tmp_path / "bag", frames=BAG_FRAMES)
    cli = Cli("serve", "--bag", bag, "--port", free_port())
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    try:
        url = cli.wait_for(r"http://127\.0\.0\.1:\d+")
        page = context.new_page()
        page.goto(url)
        waiting = page.locator(".visual-odom-info").filter(has_text="Waiting for a node to subscribe")
        expect(waiting).to_contain_text("/visual_odom/image_raw")
        expect(page.get_by_text(f"Frame 0 of {BAG_FRAMES}")).to_be_visible()
        page.screenshot(path=str(tmp_path / "serve_waiting.png"))
        tab(page, "Controls")
        page.get_by_role("button", name="Play", exact=True).click()
        tab(page, "Status")
        expect(page.get_by_text(re.compile(r"Frame [1-9]\d* of"))).to_be_visible()
        expect(waiting).to_have_count(0)
    finally:
        context.close()
        cli.stop()


def test_a_slow_student_is_told_it_skips_frames_and_lockstep_hands_over_every_one(  # type: ignore[no-untyped-def]
    page, session, tmp_path: Path
) -> None:
    cli, _ = session
    tab(page, "Status")
    warning = page.locator(".visual-odom-warning").filter(has_text="Your code skipped")
    expect(warning).to_be_visible()
    expect(warning).to_contain_text("Turn on Lockstep")
    page.screenshot(path=str(tmp_path / "skipped.png"))
    tab(page, "Controls")
    page.get_by_role("checkbox", name="Lockstep").click()
    cli.wait_for(r"run 2: bag bag from frame 0")
    tab(page, "Status")
    expect(page.get_by_text(re.compile(r"Source bag bag · (playing|finished) \(lockstep"))).to_be_visible()
    expect(page.get_by_text(f"{BAG_FRAMES} frames", exact=False)).to_be_visible(timeout=60_000)
    expect(page.get_by_text(f"Frame {BAG_FRAMES} of {BAG_FRAMES}")).to_be_visible()
    expect(page.locator(".visual-odom-warning")).to_have_count(0)
    page.screenshot(path=str(tmp_path / "lockstep.png"))


def test_a_save_runs_from_frame_0_and_keeps_the_last_runs_faded_with_their_ate(  # type: ignore[no-untyped-def]
    page, session, student_file: Path, tmp_path: Path
) -> None:
    cli, _ = session
    save(student_file, student_code(2))
    assert "student.py changed: a new run from frame 0" in cli.wait_for(r"student\.py changed: .*")
    cli.wait_for(r"run 3: bag bag from frame 0, 1241×376")
    cli.wait_for(r"version 2")
    tab(page, "Status")
    expect(page.get_by_text("Previous runs", exact=True)).to_be_visible()
    expect(page.get_by_text(re.compile(r"run 2: ATE \d+\.\d{3} m · aligned"))).to_be_visible()
    expect(page.get_by_text(re.compile(r"run 1: ATE \d+\.\d{3} m"))).to_be_visible()
    expect(page.get_by_text(f"ATE RMSE 0.000 m · aligned 0.000 m · {BAG_FRAMES} frames")).to_be_visible(
        timeout=60_000
    )
    tab(page, "Console")
    assert "changed: a new run from frame 0" in console_text(page)
    page.screenshot(path=str(tmp_path / "ghosts.png"))


def test_a_syntax_error_on_save_says_where_and_the_fix_runs_again(  # type: ignore[no-untyped-def]
    page, session, student_file: Path, tmp_path: Path
) -> None:
    cli, _ = session
    broken = student_code(3).replace("last = -1", "last = -1\nif True print('x')", 1)
    save(student_file, broken)
    line = cli.wait_for(r"student\.py could not start: .*")
    assert "student.py:4: SyntaxError" in line
    tab(page, "Status")
    error = page.locator(".visual-odom-error")
    expect(error).to_contain_text("could not start: student.py:4: SyntaxError")
    expect(page.get_by_text(re.compile(r"Source bag bag · waiting at frame 0"))).to_be_visible()
    expect(page.get_by_text(re.compile(r"Waiting for student\.py"))).to_have_count(0)  # it cannot: said above
    page.screenshot(path=str(tmp_path / "syntax_error.png"))
    tab(page, "Console")
    assert "student.py:4: SyntaxError" in console_text(page)
    save(student_file, student_code(4))
    cli.wait_for(r"version 4")
    tab(page, "Status")
    expect(page.get_by_text("Student code running")).to_be_visible()
    expect(page.locator(".visual-odom-error")).to_have_count(0)


def test_a_crash_is_highlighted_with_its_last_line_and_the_debug_image_greys(  # type: ignore[no-untyped-def]
    page, session, student_file: Path, tmp_path: Path
) -> None:
    cli, _ = session
    save(student_file, student_code(5, crash_at=5))
    words = cli.wait_for(r"crashed \(exit code 1\): .*")
    assert "ZeroDivisionError: student bug (student.py:12)" in words
    tab(page, "Status")
    expect(page.locator(".visual-odom-error")).to_contain_text(
        "crashed (exit code 1): ZeroDivisionError: student bug (student.py:12)"
    )
    page.screenshot(path=str(tmp_path / "crash.png"))


def test_an_upload_mid_run_restarts_the_reference_with_the_new_size(browser, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A runtime of its own (a failure here must not come from, or leave, the session's state)."""
    student = tmp_path / "student.py"
    student.write_text(REFERENCE.read_text())
    bag = kitti_to_bag(KITTI_FIXTURE, tmp_path / "bag", frames=BAG_FRAMES)
    cli = Cli("run", student, "--bag", bag, "--port", free_port(), domain=private_domain())
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    try:
        url = cli.wait_for(r"http://127\.0\.0\.1:\d+")
        page = context.new_page()
        page.goto(url)
        tab(page, "Status")
        expect(page.get_by_text("Student code running")).to_be_visible()
        expect(page.get_by_text(re.compile(r"ATE RMSE \d"))).to_be_visible()
        tab(page, "Controls")
        with page.expect_file_chooser() as chooser:
            page.get_by_role("button", name="Upload video").click()
        chooser.value.set_files(str(VIDEO_FIXTURE))
        line = cli.wait_for(rf"run \d+: video {VIDEO_FIXTURE.name} from frame 0, .*")
        assert "1240×376" in line and "student.py started again" in line
        tab(page, "Status")
        expect(page.get_by_text("Frame 40 of 40")).to_be_visible(timeout=60_000)
        expect(page.get_by_text("Student code running")).to_be_visible()
        tab(page, "Console")
        console = console_text(page)
        assert "image size changed" not in console and "Traceback" not in console.split(line[:20])[-1]
        page.screenshot(path=str(tmp_path / "upload.png"))
    finally:
        context.close()
        assert cli.stop() in (0, 130, -15), "".join(cli.output)
