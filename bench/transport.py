"""Frame transport figures: source -> ``WebGUI.getImage()`` latency, and lockstep throughput.

Runs the real runtime in this process and a HAL student file in its own process, on the
1241×376 frames of the fixture bag. Prints the figures; asserts nothing.

    .venv/bin/python bench/transport.py [--frames 100] [--rate 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from visual_odom.bagtools import kitti_to_bag  # noqa: E402
from visual_odom.runtime.runtime import Runtime  # noqa: E402
from visual_odom.sources import open_source  # noqa: E402

# A student loop that does nothing but take each new frame and answer it.
STUDENT = """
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


def _run(
    bag: Path, work: Path, frames: int, *, rate: float, lockstep: bool
) -> tuple[Runtime, dict[int, float], float]:
    student = work / "student.py"
    student.write_text(STUDENT)
    runtime = Runtime(open_source(bag=bag), rate=rate, lockstep=lockstep, student_path=student)
    runtime.start()
    started = time.monotonic()
    runtime.playback.finished.wait(timeout=600)
    runtime.wait_for_estimate_of_last_frame(5.0)
    wall = time.monotonic() - started
    runtime.close()
    lines = (work / "returned.txt").read_text().split()
    returned = {int(stamp): float(at) for stamp, at in zip(lines[::2], lines[1::2], strict=True)}
    return runtime, returned, wall


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument(
        "--rate", type=float, default=3.0, help="playback rate for the latency run (3 = 30 Hz)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        bag = kitti_to_bag(REPO / "fixtures" / "kitti00_100f", work / "bag", frames=args.frames)

        runtime, returned, _ = _run(bag, work, args.frames, rate=args.rate, lockstep=False)
        published = runtime.recorder.published_at
        latencies_ms = np.array([(returned[s] - published[s]) * 1e3 for s in returned if s in published])
        lost = sorted(runtime.recorder.published_at.keys() - returned.keys())
        lost = [sorted(published).index(s) for s in lost]
        hz = 10 * args.rate
        print(
            f"latency source -> WebGUI.getImage() over {len(latencies_ms)} frames of 1241x376 at {hz:g} Hz:"
        )
        median, p99 = np.median(latencies_ms), np.percentile(latencies_ms, 99)
        print(f"  median {median:.2f} ms, p99 {p99:.2f} ms, frames lost {lost}")

        runtime, returned, wall = _run(bag, work, args.frames, rate=1.0, lockstep=True)
        summary = runtime.recorder.summary()
        first, last = min(runtime.recorder.published_at.values()), max(runtime.recorder.published_at.values())
        throughput = (summary["frames_with_estimate"] - 1) / (last - first)  # type: ignore[operator]
        estimated = summary["frames_with_estimate"]
        print(f"lockstep with a do-nothing student: {estimated}/{args.frames} frames estimated,")
        turnaround = np.array(runtime.recorder.turnaround_ms())
        print(f"  throughput {throughput:.0f} frames/s (wall {wall:.2f} s including start-up)")
        median, p99 = np.median(turnaround), np.percentile(turnaround, 99)
        print(f"  frame out -> estimate in: median {median:.2f} ms, p99 {p99:.2f} ms")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
