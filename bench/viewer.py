"""What the web viewer costs: lockstep throughput and the runtime's CPU time per frame, with the
viewer and a connected browser, over ``--no-gui``.

Runs ``visual-odom run STUDENT --bag BAG --lockstep --loop`` on the fixture bag (100 frames),
alternately with ``--no-gui`` and with the viewer plus one headless chromium showing the page,
``--repeats`` times each, the students in turn, for:

- ``template``: the bundled template.py (in lockstep its 50 Hz ``Frequency.tick()`` ends early
  when the next frame is there, so it answers at 100–200 frames/s);
- ``reference``: the bundled reference solution without its ``Frequency.tick()``, so it answers
  each frame as fast as its odometry allows and any delay the viewer adds shows in full;
- ``reference-no-points``: the same with ``--no-points``: beside ``reference``, what showing
  its 3D points costs a lockstep run with the viewer (issue 11: at most 5 %).

Each student logs when it takes a new frame, so throughput (frames per second over one pass)
is measured where the student sees it, with no extra node on the bus. The measured pass is the
second one (``--no-gui``) or the first to start once the browser shows frames and its Timeline
tab (viewer), so start-up is left out and the whole pass is watched. Over that pass the runtime
process's own CPU time (user + system, from /proc; its student is a separate process) is divided
by the frames: what the viewer, its timeline's frame store and hints included, costs the
runtime. A software-rendered chromium on a shared 2-core machine competes for the same cores,
so throughput also shows the browser's cost, CPU per frame does not.

Prints each figure, then per student the ratio of the median throughputs and the median CPU per
frame with and without the viewer, and the points' cost when both reference students ran; exits
1 when the reference's throughput ratio is under 0.9.

    .venv/bin/python bench/viewer.py [--repeats 3] [--students template,reference,reference-no-points]
"""

from __future__ import annotations

import argparse
import itertools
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
from typing import NamedTuple

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


from visual_odom.bagtools import kitti_to_bag  # noqa: E402
from visual_odom.bundled import EXERCISES  # noqa: E402

STUDENTS = {
    # name: (file, the line after which the log line goes, the tick line to drop or None, its args)
    "template": (EXERCISES / "template.py", "        last_frame = WebGUI.getFrameIndex()\n", None, ()),
    "reference": (
        EXERCISES / "reference.py",
        "        last = WebGUI.getFrameIndex()\n",
        "    Frequency.tick()\n",
        (),
    ),
    "reference-no-points": (
        EXERCISES / "reference.py",
        "        last = WebGUI.getFrameIndex()\n",
        "    Frequency.tick()\n",
        ("--no-points",),
    ),
}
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


def bench_student(work: Path, name: str) -> tuple[Path, Path]:
    """The student ``name``, logging ``stamp monotonic`` for each frame it takes; (file, its log)."""
    path, anchor, tick, _ = STUDENTS[name]
    log = work / f"{name}_frames.log"
    source = path.read_text()
    if tick is not None:
        if tick not in source:
            raise RuntimeError(f"{path} changed: cannot find its {tick.strip()!r} to drop")
        source = source.replace(tick, "")
    if anchor not in source:
        raise RuntimeError(f"{path} changed: cannot find {anchor.strip()!r} to add the log line")
    source = source.replace(anchor, anchor + LOG_LINE.lstrip("\n"))
    source = source.replace(
        "import WebGUI\n", f"import WebGUI\n_bench_log = open({str(log)!r}, 'a', buffering=1)\n", 1
    )
    student = work / f"bench_{name.replace('-', '_')}.py"
    student.write_text(source)
    return student, log


def cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` itself (not its children), seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Pass(NamedTuple):
    rate_hz: float
    cpu_ms_per_frame: float


def passes(log: Path) -> list[list[float]]:
    """Times the student took each frame, pass by pass (the stamps going back start a pass)."""
    rows = [line.split() for line in log.read_text().splitlines() if line.strip()] if log.exists() else []
    stamps, times = [int(r[0]) for r in rows], [float(r[1]) for r in rows]
    starts = [0] + [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]] + [len(stamps)]
    return [times[a:b] for a, b in itertools.pairwise(starts)] if stamps else []


def pass_times(log: Path, number: int) -> list[float]:
    """Times the student took each frame of its ``number``-th pass (0-based)."""
    found = passes(log)
    return found[number] if number < len(found) else []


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


def passes_done(log: Path) -> int:
    """Passes begun in the student's log."""
    return len(passes(log))


def measure_pass(process: subprocess.Popen[str], log: Path, frames: int, begun: int) -> Pass:
    """Rate and runtime CPU per frame over the pass after the ``begun``-th: CPU read when its
    first frame is in the log and again at its last frame."""
    wait_for_log(log, lambda rows: passes_done(log) > begun)
    cpu_start, first_rows = cpu_s(process.pid), len(log.read_text().splitlines())
    wait_for_log(log, lambda rows: len(pass_times(log, begun)) >= frames or passes_done(log) > begun + 1)
    cpu_end, last_rows = cpu_s(process.pid), len(log.read_text().splitlines())
    taken = pass_times(log, begun)
    if len(taken) != frames:
        raise RuntimeError(f"the student took {len(taken)} of {frames} frames in the measured pass")
    return Pass(rate_hz(taken), 1000.0 * (cpu_end - cpu_start) / max(last_rows - first_rows, 1))


def stop(process: subprocess.Popen[str]) -> None:
    process.terminate()
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def run_without_gui(bag: Path, student: Path, args: tuple[str, ...], log: Path, frames: int) -> Pass:
    log.unlink(missing_ok=True)
    process = cli("run", student, "--bag", bag, "--lockstep", "--loop", "--no-gui", "--", *args)
    drain(process)
    try:
        return measure_pass(process, log, frames, begun=1)  # the second pass
    finally:
        stop(process)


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


def run_with_gui(bag: Path, student: Path, args: tuple[str, ...], log: Path, *, frames: int, browser) -> Pass:  # type: ignore[no-untyped-def]
    log.unlink(missing_ok=True)
    process = cli("run", student, "--bag", bag, "--lockstep", "--loop", "--port", free_port(), "--", *args)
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
        wait_for_log(log, lambda rows: len(rows) > 0)  # the student takes frames (not a placeholder)
        page.get_by_role("tab", name="Timeline").click()
        begun = passes_done(log)  # the next pass (--loop) is the watched one
        measured = measure_pass(process, log, frames, begun=begun)
        page.close()
        return measured
    finally:
        stop(process)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--students",
        default="template,reference",
        help="comma-separated: template, reference, reference-no-points (with reference: the points' cost)",
    )
    args = parser.parse_args()
    names = [n for n in args.students.split(",") if n]
    if unknown := [n for n in names if n not in STUDENTS]:
        print(
            f"bench/viewer.py: unknown student {unknown[0]!r}; choose from {', '.join(STUDENTS)}",
            file=sys.stderr,
        )
        return 1
    if not os.access(CHROMIUM, os.X_OK):
        print(f"bench/viewer.py needs {CHROMIUM} (apt-get install chromium)", file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    frames = 100
    verdict_ok = True
    with tempfile.TemporaryDirectory() as work, sync_playwright() as playwright:
        bag = kitti_to_bag(FIXTURE, Path(work) / "bag", frames=frames)
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        students = {name: bench_student(Path(work), name) for name in names}
        without: dict[str, list[Pass]] = {name: [] for name in names}
        with_gui: dict[str, list[Pass]] = {name: [] for name in names}
        for k in range(args.repeats):  # students in turn, so that a change in load hits them all
            for name, (student, log) in students.items():
                student_args = STUDENTS[name][3]
                without[name].append(run_without_gui(bag, student, student_args, log, frames))
                viewed_pass = run_with_gui(bag, student, student_args, log, frames=frames, browser=browser)
                with_gui[name].append(viewed_pass)
                bare, viewed = without[name][-1], with_gui[name][-1]
                print(
                    f"{name} pass {k + 1}: --no-gui {bare.rate_hz:.1f} frames/s "
                    f"{bare.cpu_ms_per_frame:.2f} ms CPU/frame; viewer + browser "
                    f"{viewed.rate_hz:.1f} frames/s {viewed.cpu_ms_per_frame:.2f} ms CPU/frame",
                    flush=True,
                )
        rates_with = {name: statistics.median(p.rate_hz for p in with_gui[name]) for name in names}
        for name in names:
            rate_with = rates_with[name]
            rate_without = statistics.median(p.rate_hz for p in without[name])
            cpu_with = statistics.median(p.cpu_ms_per_frame for p in with_gui[name])
            cpu_without = statistics.median(p.cpu_ms_per_frame for p in without[name])
            ratio = rate_with / rate_without
            if name == "reference" and ratio < THRESHOLD:
                verdict_ok = False
            print(
                f"{name}: lockstep throughput with viewer / without: {ratio:.3f} (medians {rate_with:.1f} / "
                f"{rate_without:.1f} frames/s); runtime CPU per frame {cpu_with:.2f} / {cpu_without:.2f} ms "
                f"(+{100.0 * (cpu_with / cpu_without - 1.0):.0f} % with the viewer)",
                flush=True,
            )
        if "reference" in names and "reference-no-points" in names:
            points = rates_with["reference"] / rates_with["reference-no-points"]
            print(
                f"3D points (WebGUI.showPoints at each keyframe, drawn by the viewer): lockstep throughput "
                f"with them / without: {points:.3f} (issue 11: at most 5 % slower, ≥ 0.95)",
                flush=True,
            )
        browser.close()
    return 0 if verdict_ok else 1


if __name__ == "__main__":
    sys.exit(main())
