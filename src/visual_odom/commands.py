"""The ``visual-odom`` commands as typed functions returning an exit code (``cli.py`` parses)."""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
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
from .bus.dds import MAX_DOMAIN_ID, claim_domain, configure_middleware, domain_in_use, private_domain
from .calibration import load_calibration
from .errors import VisualOdomError
from .evaluation import grade as grading
from .evaluation import scoring as evaluation
from .evaluation.grade import RunRecord
from .evaluation.leaderboard import format_leaderboard, write_results
from .evaluation.report import ReportTitle
from .evaluation.solutions import resolve_solutions, solution_options
from .odometer import PROG, OdometerNode, parameter_overrides_from
from .progress import Progress
from .runtime.playback import check_rate
from .runtime.runtime import LOCKSTEP_TIMEOUT_S, SUBSCRIBER_WAIT_S, LockstepGaveUp, Runtime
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


def check_source_options(options: SourceOptions) -> None:
    """Every input option's value, before anything starts (one clear error, nothing left behind)."""
    check_rate(options.rate)
    if options.fps is not None and not (options.fps > 0 and math.isfinite(options.fps)):
        raise VisualOdomError(f"--fps must be a positive number of frames per second, got {options.fps}")
    if sum((options.bag is not None, options.video is not None, options.live)) != 1:
        raise VisualOdomError("give exactly one input: --bag BAG, --video FILE or --live")


def check_port(port: int) -> None:
    if not 0 <= port <= 65535:
        raise VisualOdomError(
            f"--port must be between 0 (any free port) and 65535, got {port}; try --port 8080"
        )


def check_frames(frames: int | None) -> None:
    if frames is not None and frames < 1:
        raise VisualOdomError(f"--frames must be a positive number of frames, got {frames}")


def refuse_other_runtimes(runtime: Runtime) -> None:
    """Refuse to run beside another runtime on our domain (each would take the other's
    estimates and feed its frames to the other's student); say how to pick another domain."""
    domain = runtime.context.get_domain_id()
    if claim_domain(domain, "runtime"):
        others = runtime.other_runtimes()
        if not others:
            return
    else:
        others = ["another visual-odom process on this host"]
    free = next((d for d in range(domain + 1, MAX_DOMAIN_ID + 1) if not domain_in_use(d)), None)
    choice = f"ROS_DOMAIN_ID={free} visual-odom ..." if free is not None else "ROS_DOMAIN_ID=N with a free N"
    raise VisualOdomError(
        f"another visual-odom runtime ({', '.join(others)}) is publishing {topics.IMAGE_RAW.name} on "
        f"ROS_DOMAIN_ID={domain}; two on one domain mix their frames and estimates: stop it, or start "
        f"this one on another domain ({choice})"
    )


def _announce_domain(runtime: Runtime) -> None:
    domain = runtime.context.get_domain_id()
    reach = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    log.info(
        "ROS 2 nodes reach this runtime with: ROS_DOMAIN_ID=%d ROS_AUTOMATIC_DISCOVERY_RANGE=%s",
        domain,
        reach,
    )


@contextlib.contextmanager
def _on_private_domain() -> Iterator[int]:
    """``ROS_DOMAIN_ID`` set to a free domain of our own (the student's process inherits it)
    for the duration; the user's value afterwards."""
    user_domain = os.environ.get("ROS_DOMAIN_ID")
    domain = private_domain()
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    try:
        yield domain
    finally:
        if user_domain is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = user_domain


@contextlib.contextmanager
def _stop_signals_deferred() -> Iterator[None]:
    """While the results are written: a second Ctrl-C or SIGTERM must not cut that short (the
    clean-up it would interrupt is bounded: at most a few seconds)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    for signum in previous:
        signal.signal(signum, lambda *_: log.info("stopping already; writing the results first"))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def info(bag: Path) -> int:
    print(format_info(bag))
    return 0


def kitti2bag(seq_dir: Path, out_bag: Path, frames: int | None = None) -> int:
    with Progress("kitti2bag", frames, "frames") as bar:
        written = kitti_to_bag(
            seq_dir, out_bag, frames=frames, progress=lambda done, total: bar.update(done, total=total)
        )
    print(f"wrote {written}")
    print(format_info(written))
    return 0


def play(bag: Path, rate: float = 1.0, loop: bool = False, start_s: float = 0.0) -> int:
    """Publish a bag's topics live with their recorded QoS, like ``ros2 bag play``."""
    check_rate(rate)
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
    restart_student_each_pass: bool = False,
    reload: bool = True,
    wait: bool = True,
) -> int:
    """Run the student's file (or nothing: ``serve``) against the chosen input.

    ``reload``: each saved change to the file is a new run from frame 0. ``wait``: frame 0
    waits until the student (with no student: any node) subscribes, or Play in the viewer.
    Refuses to start beside another runtime on the same ``ROS_DOMAIN_ID``. Headless, it ends
    when the input ends or the student's process does; a headless lockstep run in which some
    frames got no estimate exits 1 and says how many."""
    check_source_options(options)
    if gui:
        check_port(port)
    # With the viewer, a C++ file that does not compile shows its errors there and the runtime serves on.
    student_path = check_student_file(student_file, build_cpp=not gui) if student_file is not None else None
    calib = load_calibration(options.calib) if options.calib is not None else None
    source: FrameSource | None = None
    if not options.live:
        source = open_source(bag=options.bag, video=options.video, fps=options.fps)
    runtime = Runtime(
        source,
        calib=calib,
        rate=options.rate,
        loop=options.loop,
        lockstep=lockstep,
        student_path=student_path,
        student_args=student_args,
        restart_student_each_pass=restart_student_each_pass,
        wait_for_listener=wait,
        hold_timeout_s=None if gui else SUBSCRIBER_WAIT_S,
        reload=reload,
        give_up=lockstep and not gui,
    )
    try:
        refuse_other_runtimes(runtime)
    except VisualOdomError:
        runtime.close()  # nothing ran: nothing to write
        raise
    _announce_domain(runtime)
    viewer = None
    try:
        if gui:
            from .viewer import Viewer

            viewer = Viewer(runtime.node, runtime, host=host, port=port)
        announce = f"visual-odom viewer: {viewer.url}" if viewer is not None else None
        code = _serve_until_done(runtime, keep_serving=gui, announce=announce)
    finally:
        with _stop_signals_deferred():
            try:
                if viewer is not None:
                    viewer.close()
            finally:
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
    if student_path is not None and runtime.student_status().state in ("crashed", "could not start"):
        return 1
    if code == 0 and lockstep and not gui and student_path is not None:
        _check_complete(summary, runtime.source_status().frame_count)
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


def _check_complete(summary: dict[str, object], frame_count: int | None) -> None:
    """An incomplete result is a failure: fewer frames estimated than the input holds."""
    published, estimated = summary["frames_published"], summary["frames_with_estimate"]
    assert isinstance(published, int) and isinstance(estimated, int)
    total = frame_count if frame_count is not None else published
    if total == 0:
        raise VisualOdomError("no frame was published: the input holds no frame that can be decoded")
    if estimated < total:
        raise VisualOdomError(
            f"incomplete result: {estimated} of {total} frames have an estimate "
            f"({published} published); see the student's output above"
        )


def _serve_until_done(
    runtime: Runtime,
    keep_serving: bool,
    give_up: Callable[[], bool] | None = None,
    announce: str | None = None,
) -> int:
    """Until the input ends (serving a viewer: until Ctrl-C, its normal end, exit 0), the student's
    process ends (headless), or ``give_up()`` says so. 130 when a headless run is interrupted.
    ``announce`` is printed first, inside: a Ctrl-C right after it (the viewer's URL) is handled
    as any other, not a traceback-free exit 130 from a viewer that had served."""
    try:
        if announce is not None:
            print(announce, flush=True)
        runtime.start()
        while not runtime.playback.finished.wait(timeout=0.2):
            if give_up is not None and give_up():
                return 0
            if not keep_serving and runtime.student_gone():
                log.info("the student code has ended; stopping")
                return 0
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
    scale: str | None = None,
    calib: Path | None = None,
    frames: int | None = None,
    json_out: Path | None = None,
    out: Path | None = None,
    frame_timeout_s: float = LOCKSTEP_TIMEOUT_S,
    record_out: Path | None = None,
) -> int:
    """Run a solution in lockstep on a bag, headless, and score its trajectory.

    ``scale`` reaches a solution that declares ``--scale`` (``gt`` by default); ``record_out``
    gets what ``grade`` needs of the run (``evaluation.grade.RunRecord``).

    It runs on a private ``ROS_DOMAIN_ID`` it picks itself (a free one; ``run.json`` with
    ``--out`` says which), so nothing else on the machine reaches its solution or its estimates.
    It gives up when the solution has published nothing by the first frame's timeout, or answers
    none of 3 frames in a row, and exits 1 (after printing the scores) when fewer frames have an
    estimate than the bag holds."""
    check_frames(frames)
    if not (frame_timeout_s > 0 and math.isfinite(frame_timeout_s)):
        raise VisualOdomError(f"--frame-timeout must be a positive number of seconds, got {frame_timeout_s}")
    student_path = check_student_file(solution)
    options = solution_options(student_path, scale)
    if options.ignored_scale:
        log.warning(
            "%s has no --scale option: --scale %s is not passed, it uses its own", student_path.name, scale
        )
    intrinsics = load_calibration(calib) if calib is not None else None
    source = open_source(bag=bag, max_frames=frames)
    if not source.has_ground_truth:
        source.close()
        raise VisualOdomError(
            f"{bag} has no {topics.GT_POSE.name}: eval needs ground truth (use run for videos)"
        )
    with _on_private_domain() as domain_id:
        runtime = Runtime(
            source,
            calib=intrinsics,
            lockstep=True,
            student_path=student_path,
            student_args=options.args,
            lockstep_timeout_s=frame_timeout_s,
            give_up=True,
            frames_ahead=1,
        )
        output: deque[str] = deque(maxlen=50)
        runtime.add_console_listener(output.append)

        def published_nothing() -> bool:
            """A frame waited out its timeout and no estimate ever came: waiting for the others is no use."""
            return runtime.recorder.lockstep_timeouts > 0 and not runtime.recorder.estimates

        started = time.monotonic()
        gave_up: LockstepGaveUp | None = None
        try:
            with Progress("eval", source.frame_count, "frames", poll=lambda: runtime.playback.frames_emitted):
                code = _serve_until_done(runtime, keep_serving=False, give_up=published_nothing)
        except LockstepGaveUp as err:  # scored and recorded as far as it went, then exit 1
            gave_up, code = err, 0
        finally:
            wall_s = time.monotonic() - started
            with _stop_signals_deferred():
                runtime.close()
    if code != 0:
        return code
    estimated, truth, with_orientation = runtime.recorder.paired()
    frames_total = source.frame_count if source.frame_count is not None else runtime.recorder.frames_published
    values = evaluation.score(
        estimated,
        truth,
        with_orientation=with_orientation,
        frames_total=frames_total,
        time_per_frame_ms=runtime.recorder.time_per_frame_ms(),
        wall_s=wall_s,
    )
    print(f"{student_path.name} (scale: {options.scale}) on {bag}:")
    print(evaluation.format_table(values))
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(values, indent=2) + "\n")
    if out is not None:
        title = ReportTitle(student_path.name, Path(bag).name, options.scale)
        evaluation.write_report(out, estimated, truth, values, title, with_orientation=with_orientation)
        runtime.recorder.write_summary(out)
    status = runtime.student_status()
    if record_out is not None:
        published = list(runtime.recorder.published_at)
        estimates = runtime.recorder.estimates
        student_lines = [line for line in output if line.strip() and not line.startswith("[")]
        record = RunRecord(
            metrics=values,
            devkit=evaluation.devkit_metrics(estimated, truth, with_orientation=with_orientation),
            scale=options.scale,
            student_state=status.state,
            exit_code=status.exit_code,
            first_missing_frame=next((i for i, s in enumerate(published) if s not in estimates), None),
            last_output_line=student_lines[-1] if student_lines else None,
            gave_up=published_nothing(),
            domain_id=domain_id,
        )
        record_out.parent.mkdir(parents=True, exist_ok=True)
        record_out.write_text(json.dumps(record._asdict(), indent=2) + "\n")
    if published_nothing():
        raise VisualOdomError(
            f"{student_path.name} published no estimate (the first frame waited {frame_timeout_s:g} s): "
            f"nothing to score; make your code call WebGUI.showEstimatedPoint for every frame"
        )
    if gave_up is not None:
        raise gave_up
    if status.state == "crashed":
        return 1
    _check_complete(runtime.recorder.summary(), frames_total)
    return 0


def grade(
    solutions: Sequence[Path],
    bags: Sequence[Path],
    *,
    scale: str | None = None,
    calib: Path | None = None,
    frames: int | None = None,
    jobs: int | None = None,
    timeout_s: float = grading.DEFAULT_TIMEOUT_S,
    frame_timeout_s: float = LOCKSTEP_TIMEOUT_S,
    out: Path = Path("grade-results"),
) -> int:
    """Every solution on every bag, as ``eval`` runs them, ``jobs`` at a time (default: one per
    core); a leaderboard, ``results.csv``/``results.json`` and ``index.html`` in ``out``."""
    resolved = resolve_solutions(list(solutions))
    out = out.resolve()  # the runs' folders are named relative to it
    if not bags:
        raise VisualOdomError("give at least one --bag BAG")
    if calib is not None:
        load_calibration(calib)  # a bad file is one error now, not one per run
    bag_names: list[str] = []
    frame_counts: list[int] = []
    for bag in bags:
        source = open_source(bag=bag, max_frames=frames)
        if not source.has_ground_truth:
            raise VisualOdomError(f"{bag} has no {topics.GT_POSE.name}: grading needs ground truth")
        frame_counts.append(source.frame_count or 0)
        name = Path(bag).resolve().name
        bag_names.append(name if name not in bag_names else f"{name}-{len(bag_names) + 1}")
    all_jobs = [
        grading.Job(solution, Path(bag).resolve(), bag_name, count, out / "runs" / solution.name / bag_name)
        for solution in resolved
        for bag, bag_name, count in zip(bags, bag_names, frame_counts, strict=True)
    ]
    eval_args = [
        *(("--scale", scale) if scale else ()),
        *(("--calib", str(calib)) if calib else ()),
        *(("--frames", str(frames)) if frames else ()),
        "--frame-timeout",
        str(frame_timeout_s),
    ]
    parallel = jobs if jobs is not None else (os.cpu_count() or 1)
    if parallel < 1:
        raise VisualOdomError(f"--jobs takes a positive number, not {parallel}")
    configure_middleware()  # the domain probes use rclpy in this process
    runner = grading.Runner(eval_args, timeout_s, out)
    done: list[dict[str, object]] = []

    def running() -> str:
        runs = list(runner.frames_done.items())
        now = [f"{job.solution.name}/{job.bag_name} {k}/{job.frames}" for job, k in runs]
        return ("running: " + ", ".join(now)) if now else ""

    log.info(
        "grading %d solutions on %d bags: %d runs, %d at a time; results in %s",
        len(resolved),
        len(bags),
        len(all_jobs),
        parallel,
        out,
    )
    bar = Progress("grade", len(all_jobs), "runs", poll=lambda: len(done), describe=running, interval_s=0.5)
    with bar:

        def finished(job: grading.Job, row: dict[str, object]) -> None:
            done.append(row)
            if not bar.terminal:
                log.info("%s on %s: %s", job.solution.name, job.bag_name, row["status"])

        try:
            rows = grading.run_jobs(all_jobs, runner, parallel, finished)
        except KeyboardInterrupt:
            log.info("interrupted: every run stopped, %d of %d were done", len(done), len(all_jobs))
            raise
    rows.sort(key=grading.sort_key)
    print(format_leaderboard(rows))
    title = f"visual-odom grade: {len(resolved)} solutions on {', '.join(bag_names)}"
    written = write_results(out, rows, title=title)
    print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def demo(gui: bool = True, host: str = "127.0.0.1", port: int = 8080) -> int:
    """The README's ``make demo``: the reference solution on the bundled KITTI frames, in the
    viewer, looping until Ctrl-C with a fresh reference process per pass, so the page is alive
    whenever it is opened (headless: scored once in lockstep, as ``eval`` does)."""
    bag = DEMO_DIR / "kitti00_100f"
    if not (bag / "metadata.yaml").is_file():
        kitti_to_bag(DEMO_SEQUENCE, bag)
    if not gui:
        return evaluate(bag, out=DEMO_DIR / "out", json_out=DEMO_DIR / "out" / "metrics.json")
    return run(
        REFERENCE,
        SourceOptions(bag=bag, loop=True),
        out=DEMO_DIR / "out",
        gui=True,
        host=host,
        port=port,
        restart_student_each_pass=True,
    )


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
