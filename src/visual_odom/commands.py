"""The ``visual-odom`` commands as typed functions returning an exit code (``cli.py`` parses)."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.utilities import ok as rclpy_ok
from rclpy.utilities import try_shutdown as rclpy_try_shutdown

from .bagtools import format_info, kitti_to_bag
from .bundled import DEMO_SEQUENCE, REFERENCE
from .bus import topics
from .bus.dds import configure_middleware
from .calibration import load_calibration
from .errors import VisualOdomError
from .evaluation import scoring as evaluation
from .odometer import PROG, OdometerNode, parameter_overrides_from
from .runtime.runtime import SUBSCRIBER_WAIT_S, Runtime
from .runtime.student import check_student_file
from .sources import FrameSource, open_source

log = logging.getLogger("visual_odom")

END_OF_INPUT_GRACE_S = 3.0
"""After the last frame, how long the student may take to estimate it."""


class SourceOptions(NamedTuple):
    """What the user chose as input, as ``run``, ``serve`` and ``eval`` take it."""

    bag: Path | None = None
    video: Path | None = None
    live: bool = False
    calib: Path | None = None
    rate: float = 1.0
    loop: bool = False
    fps: float | None = None


def info(bag: Path) -> int:
    print(format_info(bag))
    return 0


def kitti2bag(seq_dir: Path, out_bag: Path, frames: int | None = None) -> int:
    written = kitti_to_bag(seq_dir, out_bag, frames=frames)
    print(f"wrote {written}")
    print(format_info(written))
    return 0


def play(bag: Path, rate: float = 1.0, loop: bool = False, start_s: float = 0.0) -> int:
    """Publish a bag's topics live with their recorded QoS, like ``ros2 bag play``."""
    source = open_source(bag=bag, start_s=start_s)
    runtime = Runtime(source, rate=rate, loop=loop, bridge=False, wait_for_listener=False)
    log.info("playing %s at rate %g%s; Ctrl-C stops", bag, rate, ", looping" if loop else "")
    return _serve_until_done(runtime, keep_serving=False)


def run(
    student_file: Path | None,
    options: SourceOptions,
    *,
    student_args: tuple[str, ...] = (),
    lockstep: bool = False,
    out: Path | None = None,
    gui: bool = True,
    host: str = "127.0.0.1",
    port: int = 8080,
    reload: bool = True,
    wait: bool = True,
) -> int:
    """Run the student's file (or nothing: ``serve``) against the chosen input.

    ``reload``: each saved change to the file is a new run from frame 0. ``wait``: frame 0
    waits until the student (with no student: any node) subscribes, or Play in the viewer."""
    student_path = check_student_file(student_file) if student_file is not None else None
    calib = load_calibration(options.calib) if options.calib is not None else None
    source: FrameSource | None = None
    if not options.live:
        source = open_source(bag=options.bag, video=options.video, fps=options.fps)
    elif options.bag is not None or options.video is not None:
        raise VisualOdomError("give exactly one input: --bag BAG, --video FILE or --live")
    runtime = Runtime(
        source,
        calib=calib,
        rate=options.rate,
        loop=options.loop,
        lockstep=lockstep,
        student_path=student_path,
        student_args=student_args,
        wait_for_listener=wait,
        hold_timeout_s=None if gui else SUBSCRIBER_WAIT_S,
        reload=reload,
    )
    viewer = None
    try:
        if gui:
            from .viewer import Viewer

            viewer = Viewer(runtime.node, runtime, host=host, port=port)
            print(f"visual-odom viewer: {viewer.url}", flush=True)
        code = _serve_until_done(runtime, keep_serving=gui)
    finally:
        if viewer is not None:
            viewer.close()
        runtime.close()  # nothing arrives after this: what is written is what is summarised
        if out is not None:
            runtime.recorder.write(out)
        summary = runtime.recorder.summary()
        log.info(
            "processed %d frames from %s, %d with an estimate%s",
            summary["frames_published"],
            runtime.source_status().name,
            summary["frames_with_estimate"],
            f"; wrote {out}" if out is not None else "",
        )
        if student_path is not None:
            log.info("%s", skipped_words(summary["frames_skipped"], summary["frames_published"]))  # type: ignore[arg-type]
    if student_path is not None and runtime.student_status().state == "crashed":
        return 1
    return code


def skipped_words(skipped: int, published: int) -> str:
    """How many frames the student never saw, and what to do about it."""
    if skipped == 0:
        return "the student skipped no frame"
    percent = 100.0 * skipped / max(published, 1)
    return (
        f"the student skipped {skipped} of {published} frames ({percent:.0f} %): it was busy when they came; "
        "--lockstep hands over every frame"
    )


def _serve_until_done(runtime: Runtime, keep_serving: bool) -> int:
    """Until the input ends (serving a viewer: until Ctrl-C, its normal end, exit 0).
    130 when a headless run is interrupted."""
    try:
        runtime.start()
        while not runtime.playback.finished.wait(timeout=0.5):
            pass
        if runtime.playback.error is not None and not keep_serving:
            raise runtime.playback.error  # the viewer keeps serving: another source can be picked
        runtime.wait_for_estimate_of_last_frame(END_OF_INPUT_GRACE_S)
        log.info("end of input: %s", runtime.source_status().name)
        if keep_serving:
            log.info("the viewer keeps serving (restart the source there); Ctrl-C stops")
            while True:
                time.sleep(3600)  # a sleep, unlike a lock wait, is cut short by Ctrl-C and SIGTERM
        return 0
    except KeyboardInterrupt:
        log.info("interrupted; stopping")
        return 0 if keep_serving else 130


DEMO_DIR = Path("build") / "demo"
"""Where ``demo`` keeps its bag and writes its results: under the current directory."""


def evaluate(
    bag: Path,
    *,
    solution: Path = REFERENCE,
    scale: str = "gt",
    calib: Path | None = None,
    frames: int | None = None,
    json_out: Path | None = None,
    out: Path | None = None,
) -> int:
    """Run a solution in lockstep on a bag, headless, and score its trajectory."""
    student_path = check_student_file(solution)
    intrinsics = load_calibration(calib) if calib is not None else None
    source = open_source(bag=bag, max_frames=frames)
    if not source.has_ground_truth:
        raise VisualOdomError(
            f"{bag} has no {topics.GT_POSE.name}: eval needs ground truth (use run for videos)"
        )
    runtime = Runtime(
        source, calib=intrinsics, lockstep=True, student_path=student_path, student_args=("--scale", scale)
    )
    started = time.monotonic()
    try:
        code = _serve_until_done(runtime, keep_serving=False)
    finally:
        wall_s = time.monotonic() - started
        runtime.close()
    if code != 0:
        return code
    estimated, truth, with_orientation = runtime.recorder.paired()
    values = evaluation.score(
        estimated,
        truth,
        with_orientation=with_orientation,
        frames_total=runtime.recorder.frames_published,
        time_per_frame_ms=runtime.recorder.time_per_frame_ms(),
        wall_s=wall_s,
    )
    print(f"{solution.name} --scale {scale} on {bag}:")
    print(evaluation.format_table(values))
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(values, indent=2) + "\n")
    if out is not None:
        evaluation.write_report(out, estimated, truth)
    if runtime.student_status().state == "crashed":
        return 1
    return 0


def demo(gui: bool = True, host: str = "127.0.0.1", port: int = 8080) -> int:
    """The README's ``make demo``: the reference solution on the bundled KITTI frames, in the
    viewer (headless: scored in lockstep, as ``eval`` does)."""
    bag = DEMO_DIR / "kitti00_100f"
    if not (bag / "metadata.yaml").is_file():
        kitti_to_bag(DEMO_SEQUENCE, bag)
    if not gui:
        return evaluate(bag, out=DEMO_DIR / "out", json_out=DEMO_DIR / "out" / "metrics.json")
    return run(REFERENCE, SourceOptions(bag=bag), out=DEMO_DIR / "out", gui=True, host=host, port=port)


SHUTDOWN_POLL_S = 0.5
"""``odometer`` notices a shut-down context within this time."""


def odometer(argv: Sequence[str]) -> int:
    """``visual-odom odometer ARGS``: spin the node until Ctrl-C or SIGTERM."""
    try:
        overrides = parameter_overrides_from(argv)
    except SystemExit as exit_:  # --help
        return exit_.code if isinstance(exit_.code, int) else 0
    configure_middleware()
    rclpy.init(args=[PROG, *argv])
    node = None
    try:
        node = OdometerNode(parameter_overrides=overrides)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy_ok():
            # Bounded waits: rclpy's SIGTERM handler can wake a waiting executor just before it
            # shuts the context down, leaving an unbounded spin() asleep for good.
            executor.spin_once(timeout_sec=SHUTDOWN_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy_ok():  # not the shutdown racing our wait set: a real failure
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy_try_shutdown()
    return 0
