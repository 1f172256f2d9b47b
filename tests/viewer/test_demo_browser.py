"""``make demo`` in a child process, read from chromium: it loops, so the page opened 30 s after
the URL still shows frames advancing.

A module of its own: ``demo`` refuses to start beside another runtime on the same ROS domain
(as it should for a student), and module-scoped sessions of the other modules are stopped by
the time this one starts. The screenshot goes to ``build/screenshots/``.
"""

from __future__ import annotations

import time
from pathlib import Path

from playwright.sync_api import expect
from test_viewer_browser import PANEL_IMAGES, TIMEOUT_MS, image_sources
from test_viewer_timeline_browser import NEW_INPUT_IMAGE, SCREENSHOTS, status_frame

from conftest import Cli, free_port


def test_make_demo_loops_so_the_page_is_alive_after_30_s(browser, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    cli = Cli("demo", "--port", free_port(), cwd=tmp_path)
    try:
        url = cli.url(timeout=120)
        started = time.monotonic()
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        page = context.new_page()
        page.set_default_timeout(TIMEOUT_MS)
        page.goto(url)
        page.wait_for_function("() => /looping, pass 3/.test(document.body.innerText)", timeout=120_000)
        remaining = 30.0 - (time.monotonic() - started)
        if remaining > 0:
            page.wait_for_timeout(remaining * 1000)  # the requirement itself: 30 s after the URL
        first = status_frame(page)
        page.wait_for_function(
            f"""() => {{ const m = document.body.innerText.match(/Frames sent (\\d+) of 100/);
                        return m && Number(m[1]) !== {first}; }}"""
        )
        before = image_sources(page)
        page.wait_for_function(
            NEW_INPUT_IMAGE,
            arg=[PANEL_IMAGES, before[0]],
        )
        page.screenshot(path=str(SCREENSHOTS / "demo_after_30s.png"))
        page.get_by_role("tab", name="Console").click()
        expect(page.locator(".visual-odom-console")).to_contain_text("pass 3: starting reference.py afresh")
        context.close()
    finally:
        code = cli.stop()
    assert code in (0, 130, -15), "".join(cli.output)
    assert not any("viewer refresh failed" in line for line in cli.output), "".join(cli.output)
