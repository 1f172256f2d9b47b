"""The real thing: ``visual-odom run template.py --bag BAG`` in a child process, driven from chromium.

One runtime and one browser for the module; the tests run in order on the same session (bag,
downloads, then an uploaded video, then the student code stopped and restarted). Each test
saves a screenshot of the page in its tmp folder.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import expect

from conftest import KITTI_FIXTURE, VIDEO_FIXTURE, Cli, free_port
from visual_odom.bagtools import kitti_to_bag
from visual_odom.bundled import EXERCISES

TEMPLATE = EXERCISES / "template.py"
BAG_FRAMES = 30
TIMEOUT_MS = 20_000
expect.set_options(timeout=TIMEOUT_MS)
PANEL_IMAGES = 'img[src^="blob:"]'
"""The Input and Debug panels, in that order (viser shows a GUI image as a blob URL)."""


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Cli, str]]:
    bag = kitti_to_bag(KITTI_FIXTURE, tmp_path_factory.mktemp("viewer") / "bag", frames=BAG_FRAMES)
    port = free_port()
    cli = Cli("run", TEMPLATE, "--bag", bag, "--port", port, "--loop")
    try:
        url = cli.url()
        assert url == f"http://127.0.0.1:{port}"
        yield cli, url
    finally:
        code = cli.stop()
        assert code in (0, 130, -15), "".join(cli.output)


@pytest.fixture
def page(browser, session: tuple[Cli, str], tmp_path: Path):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(session[1])
    page.get_by_text("Visual odometry").wait_for()
    yield page
    page.screenshot(path=str(tmp_path / "page.png"))
    context.close()


def image_sources(page) -> list[str]:  # type: ignore[no-untyped-def]
    """``src`` of the Input and Debug panels (a new blob URL for every frame shown)."""
    return page.evaluate("(css) => Array.from(document.querySelectorAll(css)).map(i => i.src)", PANEL_IMAGES)


def wait_for_new_images(page, before: list[str], panels: tuple[int, ...] = (0, 1)) -> None:  # type: ignore[no-untyped-def]
    page.wait_for_function(
        """([css, before, panels]) => {
            const now = Array.from(document.querySelectorAll(css)).map(i => i.src);
            return panels.every(k => now[k] && now[k] !== before[k]);
        }""",
        arg=[PANEL_IMAGES, before, list(panels)],
        timeout=TIMEOUT_MS,
    )


def status_text(page) -> str:  # type: ignore[no-untyped-def]
    return page.get_by_text(re.compile(r"^Source ")).first.inner_text()


def frame_index(page) -> int:  # type: ignore[no-untyped-def]
    match = re.search(
        r"Frames sent (\d+)", page.get_by_text(re.compile(r"Frames sent \d+")).first.inner_text()
    )
    assert match is not None
    return int(match.group(1))


def test_both_image_panels_update(page) -> None:  # type: ignore[no-untyped-def]
    from playwright.sync_api import expect

    expect(page.get_by_text(f"of {BAG_FRAMES}")).to_be_visible()
    wait_for_new_images(page, ["", ""])  # the bag's frame, and the template's showImage
    first = image_sources(page)
    wait_for_new_images(page, first)  # and they keep coming
    expect(page.get_by_text("Student code running")).to_be_visible()
    expect(page.get_by_text(re.compile(r"Student loop \d+\.\d Hz"))).to_be_visible()


def test_trajectories_download_as_tum(page) -> None:  # type: ignore[no-untyped-def]
    from playwright.sync_api import expect

    expect(page.get_by_text("ATE RMSE")).to_be_visible()  # estimates paired with the bag's poses
    page.get_by_role("tab", name="Controls").click()
    for button, name in (("Ground truth", "groundtruth.tum"), ("Estimate", "estimated.tum")):
        with page.expect_download() as download:
            page.get_by_role("button", name=button, exact=True).click()
        assert download.value.suggested_filename == name
        rows = [line.split() for line in Path(download.value.path()).read_text().splitlines()]
        assert rows and all(len(row) == 8 for row in rows)
        stamps = [float(row[0]) for row in rows]
        assert stamps == sorted(stamps)
    assert [float(v) for v in rows[-1][1:4]] == [0.0, 0.0, 0.0]  # the template's estimate


def test_an_uploaded_video_becomes_the_source(page) -> None:  # type: ignore[no-untyped-def]
    from playwright.sync_api import expect

    page.get_by_role("tab", name="Controls").click()
    with page.expect_file_chooser() as chooser:
        page.get_by_role("button", name="Upload video").click()
    chooser.value.set_files(str(VIDEO_FIXTURE))
    # A rerun's upload of the same file is kept as kitti00_40f-2.mp4. Viser's client sends the
    # upload in acknowledged chunks; a software-rendered chromium on 2 cores took 25-30 s for
    # these 2.3 MB, so the wait is longer than the page's default.
    uploaded = re.escape(VIDEO_FIXTURE.stem) + r"(-\d+)?" + re.escape(VIDEO_FIXTURE.suffix)
    expect(page.get_by_text(re.compile(f"Playing uploaded {uploaded}"))).to_be_visible(timeout=90_000)
    page.get_by_role("tab", name="Timeline").click()
    expect(page.get_by_text(re.compile(f"Source video {uploaded}"))).to_be_visible()
    expect(page.get_by_text("of 40")).to_be_visible()
    expect(page.get_by_text("this source has no ground truth")).to_be_visible()
    before = image_sources(page)
    seen = frame_index(page)
    page.wait_for_function(
        """(seen) => { const m = document.body.innerText.match(/Frames sent (\\d+) of 40/);
                       return m && Number(m[1]) > seen; }""",
        arg=seen,
    )
    wait_for_new_images(page, before, panels=(0,))


def test_the_student_code_stops_and_restarts_from_the_page(page, session) -> None:  # type: ignore[no-untyped-def]
    from playwright.sync_api import expect

    cli, _ = session

    page.get_by_role("tab", name="Controls").click()
    page.get_by_role("button", name="Stop student").click()
    page.get_by_role("tab", name="Timeline").click()
    expect(page.get_by_text("Student code stopped by you")).to_be_visible()
    expect(page.get_by_text("Estimates –")).to_be_visible()  # nobody estimates any more
    page.get_by_role("tab", name="Controls").click()
    page.get_by_role("button", name="Run from start").click()
    page.get_by_role("tab", name="Timeline").click()
    expect(page.get_by_text("Student code running")).to_be_visible()
    try:
        expect(page.get_by_text(re.compile(r"Estimates \d+\.\d Hz"))).to_be_visible()  # the new process works
    except AssertionError as err:
        # Seen in 1 of 3 fresh-clone CI runs (and once before): the restarted template neither
        # loops nor estimates for 30 s. Where it waits is in its output, which the page's
        # snapshot lacks.
        raise AssertionError(f"{err}\nthe run's last output:\n{''.join(cli.output[-30:])}") from None
