"""C++ exercise figures: frame transport to a C++ HAL reader, lockstep throughput of the C++
template against the Python one, and compile / cached start times.

Runs the real runtime in this process and each student in its own process, on the 1241×376
frames of the fixture bag (bgr8 on the bus). Prints the figures; asserts nothing.

    .venv/bin/python bench/cpp.py [--frames 100] [--rate 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from visual_odom.bagtools import kitti_to_bag  # noqa: E402
from visual_odom.bundled import EXERCISES  # noqa: E402
from visual_odom.cpp import build_student  # noqa: E402
from visual_odom.runtime.runtime import Runtime  # noqa: E402
from visual_odom.sources import open_source  # noqa: E402

# Students that do nothing but take each new frame and answer it, logging when get_image
# returned it (CLOCK_MONOTONIC: time.monotonic() and std::chrono::steady_clock alike).
READER_CPP = r"""
#include <chrono>
#include <cmath>
#include <cstdio>
#include "WebGUI.hpp"
void exercise() {
  std::FILE* log = std::fopen("returned.txt", "w");
  int64_t last = -1;
  while (true) {
    cv::Mat image = WebGUI::get_image();
    if (image.empty() || WebGUI::get_frame_index() == last) continue;
    auto since_boot = std::chrono::steady_clock::now().time_since_epoch();
    double returned = std::chrono::duration<double>(since_boot).count();
    last = WebGUI::get_frame_index();
    long long stamp_ns = std::llround(WebGUI::get_image_stamp() * 1e9);
    std::fprintf(log, "%lld %.9f\n", stamp_ns, returned);
    std::fflush(log);
    WebGUI::show_estimated_point({0.0, 0.0, 0.0});
  }
}
"""
READER_PY = """
import time, WebGUI
log, last = open("returned.txt", "w", buffering=1), -1
while True:
    image = WebGUI.getImage()
    if image is None or WebGUI.getFrameIndex() == last:
        continue
    returned = time.monotonic()
    last = WebGUI.getFrameIndex()
    log.write(f"{round(WebGUI.getImageStamp() * 1e9)} {returned}\\n")
    WebGUI.showEstimatedPoint([0.0, 0.0, 0.0])
"""


def _run(bag: Path, student: Path, *, rate: float, lockstep: bool) -> Runtime:
    runtime = Runtime(open_source(bag=bag), rate=rate, lockstep=lockstep, student_path=student)
    runtime.start()
    runtime.playback.finished.wait(timeout=600)
    runtime.wait_for_estimate_of_last_frame(5.0)
    runtime.close()
    return runtime


def _latency_ms(bag: Path, student: Path, rate: float) -> tuple[np.ndarray, int]:
    """Per frame, ms from the runtime's publish to get_image returning it; and frames lost."""
    runtime = _run(bag, student, rate=rate, lockstep=False)
    lines = (student.parent / "returned.txt").read_text().split()
    returned = {int(stamp): float(at) for stamp, at in zip(lines[::2], lines[1::2], strict=True)}
    published = runtime.recorder.published_at
    ms = np.array([(returned[s] - published[s]) * 1e3 for s in returned if s in published])
    return ms, len(published.keys() - returned.keys())


def _throughput(bag: Path, student: Path) -> str:
    runtime = _run(bag, student, rate=1.0, lockstep=True)
    summary = runtime.recorder.summary()
    stamps = runtime.recorder.published_at.values()
    per_s = (int(str(summary["frames_with_estimate"])) - 1) / (max(stamps) - min(stamps))
    return f"{per_s:.1f} frames/s ({summary['frames_with_estimate']}/{summary['frames_published']} estimated)"


def _start_until_subscribed(command: list[str], cwd: Path) -> float:
    """Seconds from starting ``command`` until a frame publisher sees its subscription."""
    import rclpy
    from rclpy.context import Context

    from visual_odom.bus import topics

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_probe", context=context)
    publisher = topics.IMAGE_RAW.publisher(node)
    started = time.monotonic()
    process = subprocess.Popen(command, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while publisher.get_subscription_count() == 0:
            if time.monotonic() - started > 60:
                raise RuntimeError(f"{command[0]} never subscribed")
            time.sleep(0.005)  # rclpy offers no event for a new subscriber
        return time.monotonic() - started
    finally:
        process.terminate()
        process.wait(timeout=10)
        node.destroy_node()
        context.try_shutdown()


def _compile_and_start(work: Path) -> None:
    cache = work / "cache"
    os.environ["VISUAL_ODOM_CACHE"] = str(cache)
    student = work / "compile" / "template.cpp"
    student.parent.mkdir()
    student.write_text((EXERCISES / "template.cpp").read_text())
    cold = build_student(student, on_line=lambda _: None)
    student.write_text(student.read_text() + "// changed\n")
    warm = build_student(student, on_line=lambda _: None)
    started = time.monotonic()
    cached = build_student(student, on_line=lambda _: None)
    lookup = time.monotonic() - started
    print(
        f"compile template.cpp: cold (HAL and rclcpp subset too) {cold.seconds:.1f} s, "
        f"student file only {warm.seconds:.1f} s, unchanged (cache lookup) {lookup * 1e3:.0f} ms"
    )
    starts_cpp, starts_py = [], []
    for _ in range(5):
        t0 = time.monotonic()
        build = build_student(student, on_line=lambda _: None)
        starts_cpp.append(
            time.monotonic() - t0 + _start_until_subscribed([str(build.executable)], student.parent)
        )
        python_student = [
            sys.executable,
            "-u",
            "-m",
            "visual_odom.runtime.student_main",
            str(EXERCISES / "template.py"),
        ]
        starts_py.append(_start_until_subscribed(python_student, student.parent))
    assert cached.cached
    print(
        f"start of an unchanged file until it subscribes to frames: template.cpp median "
        f"{np.median(starts_cpp):.2f} s, template.py median {np.median(starts_py):.2f} s (5 runs each)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument(
        "--rate", type=float, default=3.0, help="playback rate for the latency run (3 = 30 Hz)"
    )
    parser.add_argument("--runs", type=int, default=3, help="latency runs per HAL")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        _compile_and_start(work)
        bag = kitti_to_bag(REPO / "fixtures" / "kitti00_100f", work / "bag", frames=args.frames)
        readers = {"C++ HAL": ("reader.cpp", READER_CPP), "Python HAL": ("reader.py", READER_PY)}
        medians: dict[str, list[float]] = {name: [] for name in readers}
        for run in range(args.runs):  # alternated, so both see the same load on a shared machine
            for name, (file_name, source) in readers.items():
                folder = work / f"{file_name}-{run}"
                folder.mkdir()
                (folder / file_name).write_text(source)
                ms, lost = _latency_ms(bag, folder / file_name, args.rate)
                medians[name].append(float(np.median(ms)))
                print(
                    f"  run {run + 1}, {name}: median {np.median(ms):.2f} ms, "
                    f"p99 {np.percentile(ms, 99):.2f} ms, {lost} of {args.frames} frames lost"
                )
        for name, values in medians.items():
            print(
                f"frame transport, source -> {name} get_image, 1241x376 bgr8 at {10 * args.rate:g} Hz: "
                f"median of {args.runs} run medians {np.median(values):.2f} ms"
            )
        for name in ("template.cpp", "template.py"):
            print(f"lockstep throughput of {name}: {_throughput(bag, EXERCISES / name)}")
        for name, (file_name, _) in readers.items():
            reader = work / f"{file_name}-0" / file_name
            print(f"lockstep throughput of a do-nothing {name} reader: {_throughput(bag, reader)}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
