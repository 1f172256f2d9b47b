"""Where the wall time of ``visual-odom eval`` goes: a breakdown, and the whole command timed.

Part 1 runs the steps of ``eval`` in this process, one at a time, on the real runtime and a real
student process (the bundled HAL reference, ``--scale gt``), and prints how long each took:
building the runtime, the student's process starting until it subscribes, the discovery settle,
the frames (per frame: out → estimate in, what the HAL measured as the solution's time, and
estimate in → next frame out; the runtime sends each frame while the student works on the last, as
``eval`` does), the end-of-input wait and the shut-down. Part 2 times
``visual-odom eval BAG`` as a user runs it, ``--repeat`` times, and prints medians against the
target (wall ≤ VO time + 2 s), the VO time read two ways: the sum of what the HAL measured, and the
odometry alone run over the same frames in this process, with nothing else going on (what the
issue calls "the odometry itself": the HAL's figure also holds the frame transfers that overlap
the solution, the runtime sending the next frame ahead). Part 3 (``--grade``) times
``visual-odom grade`` of several copies of the reference with ``--jobs 1`` and ``--jobs 2`` and
prints the throughput ratio. Asserts nothing; figures vary with the load of this shared 2-core machine.

    .venv/bin/python bench/eval.py [--data ../shared/data/kitti00_300f] [--frames N] [--repeat 3] [--grade]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "kitti00_300f"
FIXTURE = REPO / "fixtures" / "kitti00_100f"


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def _list(values: list[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def breakdown(bag: Path) -> None:
    """Part 1: the steps of ``commands.evaluate``, timed one by one in this process."""
    t0 = time.monotonic()
    from visual_odom.bundled import REFERENCE
    from visual_odom.evaluation import scoring
    from visual_odom.runtime import runtime as runtime_module
    from visual_odom.runtime.runtime import Runtime
    from visual_odom.sources import open_source

    imported = time.monotonic()
    source = open_source(bag=bag)
    runtime = Runtime(
        source, lockstep=True, student_path=REFERENCE, student_args=("--scale", "gt"), frames_ahead=1
    )
    built = time.monotonic()
    # The steps of Runtime.start(), apart (private on purpose: this is what is being timed).
    runtime._spin_thread_start()
    runtime.playback.start()  # held at frame 0 until the student listens
    runtime._await_pass_start()
    known = runtime._known_endpoints()
    assert runtime.student is not None
    runtime.student.start()
    spawned = time.monotonic()
    while not runtime._listens(known):
        time.sleep(0.005)
    listening = time.monotonic()
    settle_s = runtime_module.DISCOVERY_SETTLE_S
    runtime._settle(runtime._hold_token, known)  # the HAL handshake, at most the settle
    settled = time.monotonic()
    runtime._end_hold(None)
    runtime.playback.finished.wait()
    played = time.monotonic()
    runtime.wait_for_estimate_of_last_frame(3.0)
    ended = time.monotonic()
    recorder = runtime.recorder
    sent = sorted(recorder.published_at.items())
    out_times = [t for _, t in sent]
    in_times = [recorder.estimated_at.get(stamp) for stamp, _ in sent]
    pairs = list(zip(out_times, in_times, strict=True))
    turnaround = [(arrived - out) * 1e3 for out, arrived in pairs if arrived is not None]
    answered = [t for t in in_times if t is not None]
    intervals = [(later - earlier) * 1e3 for earlier, later in itertools.pairwise(answered)]
    processing = list(recorder.processing_ms)
    runtime.close()
    closed = time.monotonic()
    estimated, truth, with_orientation = recorder.paired()
    values = scoring.score(
        estimated,
        truth,
        with_orientation=with_orientation,
        frames_total=len(sent),
        time_per_frame_ms=processing,
        wall_s=ended - spawned,
    )
    scored = time.monotonic()
    frames = len(sent)
    print(
        f"breakdown, one eval of the reference --scale gt on {bag} "
        f"({frames} frames, {len(estimated)} estimated)"
    )
    rows = [
        ("import visual_odom (runtime, scoring)", imported - t0),
        ("open the bag, build the runtime", built - imported),
        ("student process: start until it subscribes", listening - spawned),
        (f"discovery settle / HAL handshake (≤ {settle_s:g} s)", settled - listening),
        ("frames: first out until the last is handed over", played - settled),
        ("end of input: the last frame's estimate", ended - played),
        ("close: student stopped, executor, participant", closed - ended),
        ("score", scored - closed),
    ]
    for label, seconds in rows:
        print(f"  {label:<52} {seconds:7.3f} s")
    print(f"  {'eval wall_s (student start .. last estimate)':<52} {ended - spawned:7.3f} s")
    vo_s = sum(processing) / 1e3
    print(f"  {'VO time: sum of what the HAL measured':<52} {vo_s:7.3f} s")
    print(
        f"  per frame (median ms): estimate to next estimate {_median(intervals):.2f}, of which the "
        f"solution (HAL) {_median(processing):.2f}; frame out -> its estimate in {_median(turnaround):.2f} "
        f"(sent while the student works on the frame before); first frame out -> estimate "
        f"{turnaround[0] if turnaround else float('nan'):.0f} ms"
    )
    print(f"  ate_sim3_rmse_m {values['ate_sim3_rmse_m']}")


def odometry_alone_s(bag: Path) -> float:
    """The reference odometry (``--scale gt``) over the bag's frames in this process, timed per
    frame as the HAL times it, frames read beforehand: seconds in all."""
    from visual_odom.odometry import (
        GroundPlaneParams,
        MotionTracker,
        OdometryParams,
        TrajectoryEstimator,
        scale_policy,
    )
    from visual_odom.sources import open_source

    source = open_source(bag=bag)
    items = list(source.items())
    source.close()
    images = [item.frame.image for item in items if item.frame is not None]
    truth = [item.ground_truth.xyz for item in items if item.ground_truth is not None]
    camera = source.intrinsics
    assert camera is not None, f"{bag} has no camera_info"
    policy = scale_policy("gt", true_positions_m=dict(enumerate(truth)), ground=GroundPlaneParams(1.65, 0.0))
    odometer = TrajectoryEstimator(MotionTracker(camera.matrix, OdometryParams()), policy)
    seconds = 0.0
    for image in images:
        started = time.perf_counter()
        odometer.process(image)
        seconds += time.perf_counter() - started
    return seconds


def command(bag: Path, repeat: int, env: dict[str, str]) -> None:
    """Part 2: ``visual-odom eval BAG`` as a user runs it."""
    totals, walls, vo_ms, frames = [], [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            json_out = Path(tmp) / "metrics.json"
            started = time.monotonic()
            result = subprocess.run(
                [sys.executable, "-m", "visual_odom.cli", "eval", str(bag), "--json", str(json_out)],
                capture_output=True,
                text=True,
                env=env,
                check=False,
            )
            totals.append(time.monotonic() - started)
            if result.returncode != 0:
                raise SystemExit(f"eval failed:\n{result.stdout}{result.stderr}")
            values = json.loads(json_out.read_text())
            walls.append(values["wall_s"])
            vo_ms.append(values["vo_ms_per_frame_median"])
            frames = values["frames_total"]
    vo_s = _median(vo_ms) * frames / 1e3
    alone_s = odometry_alone_s(bag)
    print(f"visual-odom eval BAG, {repeat} runs, medians ({frames} frames):")
    print(f"  command, start to exit       {_median(totals):6.2f} s  (runs: {_list(totals)})")
    print(f"  printed wall_s               {_median(walls):6.2f} s  (runs: {_list(walls)})")
    print(f"  VO time (median ms × frames) {vo_s:6.2f} s  ({_median(vo_ms):.2f} ms/frame)")
    print(f"  odometry alone, this process   {alone_s:6.2f} s  ({alone_s / frames * 1e3:.2f} ms/frame)")
    for label, seconds in (("the HAL's VO", vo_s), ("the odometry alone", alone_s)):
        met = "met" if _median(walls) <= seconds + 2 else "NOT met"
        print(f"  target wall_s ≤ {label} + 2 s = {seconds + 2:.2f} s: {met}")


def grade_throughput(bag: Path, copies: int, repeat: int, env: dict[str, str]) -> None:
    """Part 3: ``visual-odom grade`` of ``copies`` reference solutions, 1 job against 2."""
    from visual_odom.bundled import REFERENCE

    with tempfile.TemporaryDirectory() as tmp:
        solutions = []
        for k in range(copies):
            folder = Path(tmp) / f"student{k:02d}"
            folder.mkdir()
            (folder / "exercise.py").write_text(REFERENCE.read_text())
            solutions.append(str(folder))
        seconds: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(repeat):
            for jobs in (1, 2):
                started = time.monotonic()
                result = subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "visual_odom.cli",
                        "grade",
                        *solutions,
                        "--bag",
                        str(bag),
                        "--jobs",
                        str(jobs),
                        "--out",
                        str(Path(tmp) / f"out{jobs}"),
                    ],
                    capture_output=True,
                    text=True,
                    env=env,
                    check=False,
                )
                seconds[jobs].append(time.monotonic() - started)
                if result.returncode != 0:
                    raise SystemExit(f"grade failed:\n{result.stdout}{result.stderr}")
    one, two = _median(seconds[1]), _median(seconds[2])
    print(f"visual-odom grade, {copies} copies of the reference on {bag}, {repeat} runs each, medians:")
    print(f"  --jobs 1  {one:6.2f} s  ({copies / one:.3f} runs/s; runs: {_list(seconds[1])})")
    print(f"  --jobs 2  {two:6.2f} s  ({copies / two:.3f} runs/s; runs: {_list(seconds[2])})")
    print(f"  throughput ratio 2 jobs / 1 job: {one / two:.2f}  (on {os.cpu_count()} cores, shared)")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA if DEFAULT_DATA.is_dir() else FIXTURE)
    parser.add_argument("--frames", type=int, help="convert only the first N frames")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--grade", action="store_true", help="also time grade, 1 job against 2")
    parser.add_argument("--copies", type=int, default=4, help="solutions graded by --grade")
    parser.add_argument("--grade-frames", type=int, default=100, help="frames of the bag --grade uses")
    parser.add_argument("--skip-breakdown", action="store_true")
    args = parser.parse_args()
    # Its own domain, on this host only: other sessions on the machine must not cross in.
    env = os.environ.copy()
    env.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.update(env)

    from visual_odom.bagtools import kitti_to_bag

    with tempfile.TemporaryDirectory() as tmp:
        bag = kitti_to_bag(args.data, Path(tmp) / "bag", frames=args.frames)
        if not args.skip_breakdown:
            breakdown(bag)
        command(bag, args.repeat, env)
        if args.grade:
            small = kitti_to_bag(args.data, Path(tmp) / "small", frames=args.grade_frames)
            grade_throughput(small, args.copies, args.repeat, env)


if __name__ == "__main__":
    main()
