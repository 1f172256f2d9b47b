"""What the web viewer costs: lockstep throughput with the viewer and a connected browser, over ``--no-gui``.

Runs ``visual-odom run STUDENT --bag BAG --lockstep`` on the fixture bag (100 frames),
alternately with ``--no-gui`` and with the viewer plus one headless chromium showing the page,
``--repeats`` times each. STUDENT is the bundled template.py plus one line that logs
when it takes each new frame, so throughput (frames per second over one pass of the bag) is
measured where the student sees it, with no extra node on the bus. With the viewer, the
measured pass is started from the page (Restart) once the browser shows frames and the first
pass is over, so the whole pass is watched. Prints each figure and the ratio of the medians;
exits 1 when the ratio is under 0.9.

    .venv/bin/python bench/viewer.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import queue
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


from visual_odom.bagtools import kitti_to_bag  # noqa: E402
from visual_odom.bundled import EXERCISES  # noqa: E402

TEMPLATE = EXERCISES / "template.py"
FIXTURE = REPO / "fixtures" / "kitti00_100f"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
WARM_UP_FRAMES = 5
"""Frames at the start of a pass left out of its rate (process start-up, first matches)."""
THRESHOLD = 0.9


LOG_LINE = """
        _bench_log.write(f"{round(WebGUI.getImageStamp() * 1e9)} {__import__('time').monotonic()}\\n")
"""


def bench_student(work: Path, paced: bool = True) -> tuple[Path, Path]:
    """The template, logging ``stamp monotonic`` for each frame it takes; (file, its log).

    ``paced=False`` drops the template's ``Frequency.tick()`` (its 50 Hz loop), so the student
    answers as fast as the bus lets it and any latency the viewer adds shows in full."""
    log = work / "frames.log"
    source = TEMPLATE.read_text()
    if not paced:
        if "    Frequency.tick()\n" not in source:
            raise RuntimeError(f"{TEMPLATE} changed: cannot find its Frequency.tick() to drop")
        source = source.replace("    Frequency.tick()\n", "")
    anchor = "        last_frame = WebGUI.getFrameIndex()\n"
    if anchor not in source:
        raise RuntimeError(f"{TEMPLATE} changed: cannot find {anchor.strip()!r} to add the log line")
    source = source.replace(anchor, anchor + LOG_LINE.lstrip("\n"))
    source = source.replace(
        "import WebGUI\n", f"import WebGUI\n_bench_log = open({str(log)!r}, 'a', buffering=1)\n", 1
    )
    student = work / "bench_student.py"
    student.write_text(source)
    return student, log


def last_pass(log: Path) -> list[float]:
    """Times the student took each frame of the newest pass (since the stamps last went back)."""
    rows = [line.split() for line in log.read_text().splitlines() if line.strip()]
    stamps, times = [int(r[0]) for r in rows], [float(r[1]) for r in rows]
    start = max((i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]), default=0)
    return times[start:]


def rate_hz(arrivals: list[float]) -> float:
    kept = arrivals[WARM_UP_FRAMES:]
    if len(kept) < 2:
        raise RuntimeError(f"only {len(arrivals)} estimates in the pass")
    return (len(kept) - 1) / (kept[-1] - kept[0])


def cli(*args: object) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "visual_odom.cli", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=os.environ.copy(),
    )


def drain(process: subprocess.Popen[str]) -> queue.Queue[str]:
    lines: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            lines.put(line)

    threading.Thread(target=pump, daemon=True).start()
    return lines


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_without_gui(bag: Path, student: Path, log: Path, frames: int) -> float:
    log.unlink(missing_ok=True)
    process = cli("run", student, "--bag", bag, "--lockstep", "--no-gui")
    drain(process)
    if process.wait(timeout=600) != 0:
        raise RuntimeError("visual-odom run --no-gui failed")
    taken = last_pass(log)
    if len(taken) != frames:
        raise RuntimeError(f"--no-gui: the student took {len(taken)} of {frames} frames")
    return rate_hz(taken)


def wait_for_log(log: Path, done, timeout: float = 300.0) -> None:  # type: ignore[no-untyped-def]
    """Until ``done(rows)`` holds for the student's log (it announces nothing; polled at 20 Hz)."""
    deadline = time.monotonic() + timeout
    while True:
        rows = log.read_text().splitlines() if log.exists() else []
        if done(rows):
            return
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out: the student's log holds {len(rows)} frames")
        time.sleep(0.05)


def run_with_gui(bag: Path, student: Path, log: Path, frames: int, browser) -> float:  # type: ignore[no-untyped-def]
    log.unlink(missing_ok=True)
    process = cli("run", student, "--bag", bag, "--lockstep", "--port", free_port())
    lines = drain(process)
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None:
            match = re.search(
                r"visual-odom viewer: (http://\S+)", lines.get(timeout=max(deadline - time.monotonic(), 0.1))
            )
            url = match.group(1) if match else None
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.set_default_timeout(120_000)
        page.goto(url)
        page.wait_for_function("() => document.querySelectorAll('img[src^=\"blob:\"]').length >= 2")
        wait_for_log(log, lambda rows: len(rows) >= frames)  # the first pass, before the page watched
        page.get_by_role("tab", name="Controls").click()
        page.get_by_role("button", name="Restart", exact=True).click()  # the watched pass
        page.get_by_role("tab", name="Status").click()
        wait_for_log(log, lambda rows: len(rows) > frames and len(last_pass(log)) >= frames)
        page.close()
        taken = last_pass(log)
        if len(taken) != frames:
            raise RuntimeError(
                f"viewer: the student took {len(taken)} of {frames} frames in the watched pass"
            )
        return rate_hz(taken)
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--unpaced",
        action="store_true",
        help="drop the template's 50 Hz Frequency.tick(): a student as fast as the bus (more sensitive)",
    )
    args = parser.parse_args()
    if not os.access(CHROMIUM, os.X_OK):
        print(f"bench/viewer.py needs {CHROMIUM} (apt-get install chromium)", file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    frames = 100
    without, with_gui = [], []
    with tempfile.TemporaryDirectory() as work, sync_playwright() as playwright:
        bag = kitti_to_bag(FIXTURE, Path(work) / "bag", frames=frames)
        student, log = bench_student(Path(work), paced=not args.unpaced)
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        for k in range(args.repeats):
            without.append(run_without_gui(bag, student, log, frames))
            with_gui.append(run_with_gui(bag, student, log, frames, browser))
            rates = f"--no-gui {without[-1]:.1f} frames/s, viewer + browser {with_gui[-1]:.1f} frames/s"
            print(f"pass {k + 1}: {rates}", flush=True)
        browser.close()
    ratio = statistics.median(with_gui) / statistics.median(without)
    verdict = "ok" if ratio >= THRESHOLD else f"UNDER {THRESHOLD}"
    print(
        f"lockstep throughput with viewer / without: {ratio:.3f} ({verdict}; medians "
        f"{statistics.median(with_gui):.1f} / {statistics.median(without):.1f} frames/s)"
    )
    return 0 if ratio >= THRESHOLD else 1


if __name__ == "__main__":
    sys.exit(main())
