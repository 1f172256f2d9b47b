"""``visual-odom grade``: three solutions (the reference, one that crashes at frame 10, one that
never publishes) on two small bags, for real; hangs, Ctrl-C, domains and the HTML page."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from playwright.sync_api import Browser

from conftest import KITTI_FIXTURE, SharedMemoryWatch, run_cli, wait_until
from visual_odom.bundled import REFERENCE

CRASHER = """\
import WebGUI, Frequency

last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        if last == 10:
            raise RuntimeError(f"lost it at frame {last}")
        WebGUI.showEstimatedPoint(WebGUI.getGT())
    Frequency.tick()
"""

SILENT = """\
import WebGUI, Frequency

while True:
    WebGUI.getImage()  # reads every frame, estimates none
    Frequency.tick()
"""

HALF = """\
import WebGUI, Frequency

last = -1
while True:
    image = WebGUI.getImage()
    if image is not None and WebGUI.getFrameIndex() != last:
        last = WebGUI.getFrameIndex()
        if last < 12:
            WebGUI.showEstimatedPoint(WebGUI.getGT())
    Frequency.tick()
"""

HANG = """\
import time

while True:  # subscribes to nothing, never ends
    time.sleep(1)
"""


def _solution(root: Path, name: str, text: str) -> Path:
    folder = root / name
    folder.mkdir()
    (folder / "exercise.py").write_text(text)
    return folder


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    from visual_odom.bagtools import kitti_to_bag

    root = tmp_path_factory.mktemp("grade_bags")
    return [
        kitti_to_bag(KITTI_FIXTURE, root / "short20", frames=20),
        kitti_to_bag(KITTI_FIXTURE, root / "short30", frames=30),
    ]


def _processes_mentioning(text: str) -> list[str]:
    """Command lines of live processes that name ``text`` (our runs name their tmp folder)."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            args = cmdline.read_bytes().split(b"\0")
        except OSError:
            continue
        joined = b" ".join(args).decode(errors="replace")
        if text in joined and str(os.getpid()) != cmdline.parent.name:
            found.append(joined)
    return found


@pytest.fixture(scope="module")
def graded(
    bags: list[Path], tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, subprocess.CompletedProcess[str], set[str]]:
    root = tmp_path_factory.mktemp("graded")
    solutions = [REFERENCE, _solution(root, "crasher", CRASHER), _solution(root, "silent", SILENT)]
    with SharedMemoryWatch(str(root)) as watch:
        result = run_cli(
            "grade",
            *solutions,
            "--bag",
            *bags,
            "--jobs",
            "2",
            "--frame-timeout",
            "2",
            "--out",
            root / "out",
            timeout=400,
        )
    assert watch.seen  # the watch saw the runs' segments
    return root, result, set(watch.left_behind())


@pytest.mark.slow
def test_grade_gives_each_run_its_row_and_status(
    graded: tuple[Path, subprocess.CompletedProcess[str], set[str]],
) -> None:
    root, result, _ = graded
    assert result.returncode == 0, result.stdout + result.stderr
    rows = json.loads((root / "out" / "results.json").read_text())
    by_run = {(row["solution"], row["bag"]): row for row in rows}
    assert set(by_run) == {(s, b) for s in ("reference", "crasher", "silent") for b in ("short20", "short30")}
    for bag, frames in (("short20", 20), ("short30", 30)):
        reference = by_run[("reference", bag)]
        assert reference["status"] == "ok" and reference["frames_estimated"] == frames
        assert reference["ate_sim3_rmse_m"] < 0.1 and reference["scale"] == "--scale gt"
        assert reference["devkit_segments"].startswith("none: the drive")  # under 100 m
        crashed = by_run[("crasher", bag)]
        assert crashed["status"] == "crashed at frame 10: RuntimeError: lost it at frame 10", crashed
        assert crashed["frames_estimated"] == 10 and crashed["scale"] == "its own (no --scale option)"
        assert by_run[("silent", bag)]["status"] == "published nothing"
        assert by_run[("silent", bag)]["ate_sim3_rmse_m"] is None
    assert [row["status"] for row in rows[:2]] == ["ok", "ok"]  # the leaderboard puts them first
    for name in ("reference", "crasher", "silent"):
        assert name in result.stdout  # the terminal table
    csv_lines = (root / "out" / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 7 and csv_lines[0].startswith("solution,bag,status,")
    run = root / "out" / by_run[("reference", "short30")]["run"]
    for name in (
        "report.png",
        "report.svg",
        "estimated.tum",
        "groundtruth.tum",
        "estimated.kitti",
        "groundtruth.kitti",
    ):
        assert (run / name).is_file(), name
    assert len((run / "estimated.tum").read_text().splitlines()) == 30


@pytest.mark.slow
def test_grade_runs_on_domains_of_their_own_and_leaves_nothing(
    graded: tuple[Path, subprocess.CompletedProcess[str], set[str]],
) -> None:
    root, _, left_behind = graded
    rows = json.loads((root / "out" / "results.json").read_text())
    domains = [row["domain_id"] for row in rows if row["domain_id"] is not None]
    assert len(domains) == 6
    assert str(os.environ["ROS_DOMAIN_ID"]) not in {str(d) for d in domains}  # never this session's
    assert _processes_mentioning(str(root)) == []
    assert left_behind == set()  # segments made during the grade whose owner is gone


@pytest.mark.slow
def test_grade_reports_a_hang_and_part_of_the_frames(bags: list[Path], tmp_path: Path) -> None:
    hang = run_cli(
        "grade",
        _solution(tmp_path, "hang", HANG),
        "--bag",
        bags[0],
        "--timeout",
        "8",
        "--out",
        tmp_path / "hang",
        timeout=200,
    )
    half = run_cli(
        "grade",
        _solution(tmp_path, "half", HALF),
        "--bag",
        bags[0],
        "--frame-timeout",
        "0.5",
        "--out",
        tmp_path / "half",
        timeout=300,
    )
    for result in (hang, half):
        assert result.returncode == 0, result.stdout + result.stderr
    [hung] = json.loads((tmp_path / "hang" / "results.json").read_text())
    assert hung["status"] == "timed out after 8 s (0 of 20 frames sent)"
    [partial] = json.loads((tmp_path / "half" / "results.json").read_text())
    assert partial["status"] == "12 of 20 frames"
    assert _processes_mentioning(str(tmp_path)) == []


@pytest.mark.slow
def test_ctrl_c_stops_every_run_and_leaves_nothing(bags: list[Path], tmp_path: Path) -> None:
    solutions = [_solution(tmp_path, "slow_a", SILENT), _solution(tmp_path, "slow_b", SILENT)]
    watch = SharedMemoryWatch(str(tmp_path)).__enter__()
    grade = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "visual_odom.cli",
            "grade",
            *map(str, solutions),
            "--bag",
            str(bags[1]),
            "--jobs",
            "2",
            "--frame-timeout",
            "60",
            "--out",
            str(tmp_path / "out"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
    )

    def students() -> list[str]:
        return [c for c in _processes_mentioning(str(tmp_path)) if "student_main" in c]

    assert wait_until(lambda: len(students()) == 2, timeout=60), _processes_mentioning(str(tmp_path))
    grade.send_signal(signal.SIGINT)  # what Ctrl-C sends it
    _, err = grade.communicate(timeout=60)
    assert grade.returncode == 130, err
    assert wait_until(lambda: _processes_mentioning(str(tmp_path)) == [], timeout=5), _processes_mentioning(
        str(tmp_path)
    )
    watch.__exit__()
    assert watch.seen and watch.left_behind() == []
    assert "interrupted" in err


def test_grade_rejects_bad_input_in_one_line(bags: list[Path], tmp_path: Path) -> None:
    for args in (
        ("grade", tmp_path / "nobody", "--bag", bags[0]),
        ("grade", REFERENCE, "--bag", tmp_path / "no_bag"),
    ):
        result = run_cli(*args)
        assert result.returncode == 1
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("visual-odom: error: "), result.stderr


@pytest.mark.browser
@pytest.mark.slow
def test_the_html_sorts_by_a_column(
    graded: tuple[Path, subprocess.CompletedProcess[str], set[str]], browser: Browser
) -> None:
    root, _, _ = graded
    page = browser.new_page()
    try:
        page.goto((root / "out" / "index.html").as_uri())
        headers = page.locator("#results thead th").all_inner_texts()
        column = headers.index("ate_sim3_rmse_m")

        def values() -> list[str]:
            cells = page.locator(f"#results tbody tr td:nth-child({column + 1})")
            return [str(v) for v in cells.evaluate_all("cells => cells.map(c => c.dataset.value)")]

        page.locator("#results thead th", has_text="solution").first.click()
        page.locator("#results thead th", has_text="ate_sim3_rmse_m").click()
        ascending = values()
        numbers = [float(v) for v in ascending if v]
        assert numbers == sorted(numbers) and len(numbers) == 4
        assert ascending[-2:] == ["", ""]  # the two that published nothing come last
        page.locator("#results thead th", has_text="ate_sim3_rmse_m").click()
        descending = [float(v) for v in values() if v]
        assert descending == sorted(numbers, reverse=True)
        link = page.locator("#results tbody tr a", has_text="report.png").first.get_attribute("href")
        assert link is not None and (root / "out" / link).is_file()
    finally:
        page.close()
