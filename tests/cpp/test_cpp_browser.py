"""A C++ file in the real viewer, driven from Debian's chromium: its compile error in the page's
console, then the fixed file restarted from the page."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, expect

from conftest import KITTI_FIXTURE
from viewer.test_viewer_browser import Cli, free_port
from visual_odom.bagtools import kitti_to_bag
from visual_odom.bundled import EXERCISES

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TIMEOUT_MS = 60_000  # a cold compile of the HAL on a loaded 2-core machine
BROKEN = '#include "WebGUI.hpp"\nvoid exercise() {\n  WebGUI::show_estimated_point(1.0);\n}\n'


@pytest.fixture
def session(tmp_path: Path) -> Iterator[tuple[Cli, str, Path]]:
    bag = kitti_to_bag(KITTI_FIXTURE, tmp_path / "bag", frames=30)
    student = tmp_path / "exercise.cpp"
    student.write_text(BROKEN)
    cli = Cli("run", student, "--bag", bag, "--port", free_port(), "--loop")
    try:
        yield cli, cli.url(), student
    finally:
        assert cli.stop() in (0, 130, -15), "".join(cli.output)


def test_a_compile_error_shows_in_the_page_and_saving_the_fixed_file_runs_it(
    browser: Browser, session: tuple[Cli, str, Path], tmp_path: Path
) -> None:
    cli, url, student = session
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    try:
        page.goto(url)
        page.get_by_text("Visual odometry").wait_for()
        page.get_by_role("tab", name="Console").click()
        expect(page.get_by_text(re.compile(r"exercise\.cpp:3:\d+: error"))).to_be_visible(timeout=TIMEOUT_MS)
        page.get_by_role("tab", name="Timeline").click()  # the status sits above the tabs; errors here
        expect(page.get_by_text(re.compile(r"Student code could not start"))).to_be_visible(
            timeout=TIMEOUT_MS
        )
        student.write_text((EXERCISES / "template.cpp").read_text())  # saved fixed: a new run (issue 8)
        expect(page.get_by_text("Student code running")).to_be_visible(timeout=TIMEOUT_MS)
        expect(page.get_by_text(re.compile(r"Estimates \d+\.\d Hz"))).to_be_visible(timeout=TIMEOUT_MS)
        page.screenshot(path=str(tmp_path / "page.png"))
    finally:
        context.close()
    assert any("compiled exercise.cpp in" in line for line in cli.output)
