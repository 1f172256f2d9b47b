"""``visual-odom``: a thin argparse layer over ``commands``; known errors become one line, exit 1."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from . import commands
from .bundled import REFERENCE
from .bus.dds import configure_middleware, exit_process
from .errors import VisualOdomError
from .evaluation.grade import DEFAULT_TIMEOUT_S
from .odometry import SCALE_NAMES
from .runtime.runtime import LOCKSTEP_TIMEOUT_S


def _add_source_options(parser: argparse.ArgumentParser, *, required: bool) -> None:
    group = parser.add_mutually_exclusive_group(required=required)
    group.add_argument("--bag", type=Path, help="ROS 2 bag (folder, .db3 or .mcap) with the KITTI topics")
    group.add_argument("--video", type=Path, help="video file (mp4, avi, mkv, mov); no ground truth")
    group.add_argument("--live", action="store_true", help="take the KITTI topics published by others")
    parser.add_argument("--calib", type=Path, help="KITTI calib.txt (P0:) or camera_info YAML")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    parser.add_argument("--loop", action="store_true", help="start over at the end of the input")
    parser.add_argument("--fps", type=float, help="video frame rate, overriding the file's")


def _add_discovery_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--discovery",
        choices=("localhost", "subnet"),
        help="how far ROS 2 discovery reaches (default: localhost, unless ROS_AUTOMATIC_DISCOVERY_RANGE "
        "is set). subnet lets nodes on other hosts connect, and sends the camera stream, the "
        "estimates and the student's topics to anyone on the network on the same ROS_DOMAIN_ID",
    )


def _add_viewer_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="viewer address (default 127.0.0.1)")
    parser.add_argument(
        "--port", type=int, default=8080, help="viewer port, or the next free one (default 8080)"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="visual-odom",
        description=(
            "Runtime, web viewer, bag tools and reference solution of the Visual 3D Odometry exercise."
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="topics, types, counts, duration and recorded QoS of a bag")
    p.add_argument("bag", type=Path)

    p = sub.add_parser("play", help="publish a bag live with its recorded QoS (like ros2 bag play)")
    p.add_argument("bag", type=Path)
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--loop", action="store_true")
    p.add_argument("--start", type=float, default=0.0, metavar="SECONDS", help="skip the first SECONDS")
    _add_discovery_option(p)

    p = sub.add_parser("kitti2bag", help="convert a KITTI odometry sequence folder into a ROS 2 bag")
    p.add_argument("seq_dir", type=Path)
    p.add_argument("out_bag", type=Path)
    p.add_argument("--frames", type=int, help="convert only the first N frames")

    p = sub.add_parser(
        "run",
        help="run a student file (HAL or ROS 2-direct) against a bag, video or live topics",
        epilog="Arguments after -- go to the student's file, e.g. -- --scale ground",
    )
    p.add_argument("file", type=Path)
    _add_source_options(p, required=True)
    p.add_argument("--lockstep", action="store_true", help="hand each frame once; wait for its estimate")
    p.add_argument("--out", type=Path, help="write estimated.tum, groundtruth.tum and run.json here")
    p.add_argument("--no-gui", action="store_true", help="no web viewer")
    p.add_argument("--no-reload", action="store_true", help="do not start a new run when FILE is saved")
    p.add_argument("--no-wait", action="store_true", help="play at once, before FILE subscribes to the input")
    _add_viewer_options(p)
    _add_discovery_option(p)

    p = sub.add_parser("serve", help="runtime and viewer with no student code (for nodes started elsewhere)")
    _add_source_options(p, required=True)
    p.add_argument("--no-wait", action="store_true", help="play at once, before a node subscribes")
    _add_viewer_options(p)
    _add_discovery_option(p)

    p = sub.add_parser(
        "eval", help="run a solution (default: the reference) in lockstep on a bag and score it"
    )
    p.add_argument("bag", type=Path)
    p.add_argument(
        "--solution", type=Path, help="HAL or ROS 2-direct file (default: the bundled reference.py)"
    )
    p.add_argument(
        "--scale",
        choices=SCALE_NAMES,
        help="passed to a solution that has a --scale option (default there: gt)",
    )
    p.add_argument("--calib", type=Path)
    p.add_argument("--frames", type=int, help="only the first N frames")
    p.add_argument("--json", type=Path, dest="json_out", help="write the metrics here")
    p.add_argument("--out", type=Path, help="write trajectories (TUM, KITTI) and report.png/.svg here")
    p.add_argument(
        "--frame-timeout",
        type=float,
        default=LOCKSTEP_TIMEOUT_S,
        metavar="S",
        help=f"lockstep's wait for each frame's estimate (default {LOCKSTEP_TIMEOUT_S:g} s)",
    )
    p.add_argument("--record-json", type=Path, help=argparse.SUPPRESS)  # what grade reads of a run

    p = sub.add_parser(
        "grade", help="run every solution on every bag as eval does, in parallel, and rank them"
    )
    p.add_argument(
        "solutions",
        type=Path,
        nargs="+",
        metavar="SOLUTION",
        help="a .py file, or a student's folder with exercise.py inside",
    )
    p.add_argument("--bag", type=Path, nargs="+", required=True, action="extend", dest="bags", metavar="BAG")
    p.add_argument("--scale", choices=SCALE_NAMES, help="passed to the solutions that have a --scale option")
    p.add_argument("--calib", type=Path)
    p.add_argument("--frames", type=int, help="only the first N frames of each bag")
    p.add_argument("--jobs", type=int, help="runs at a time (default: one per core)")
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"a run still going after S seconds is stopped (default {DEFAULT_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--frame-timeout",
        type=float,
        default=LOCKSTEP_TIMEOUT_S,
        metavar="S",
        help=f"lockstep's wait for each frame's estimate (default {LOCKSTEP_TIMEOUT_S:g} s)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("grade-results"),
        help="results.csv, results.json, index.html and runs/ (default ./grade-results)",
    )

    sub.add_parser(
        "odometer",
        help="the reference odometry as a ROS 2 node (like viso2_ros mono_odometer); see its --help",
    )

    p = sub.add_parser(
        "demo", help="the reference solution on the bundled KITTI frames, in the viewer (make demo)"
    )
    p.add_argument("--no-gui", action="store_true", help="headless: score it in lockstep instead")
    _add_viewer_options(p)
    return parser


def _source_options(args: argparse.Namespace) -> commands.SourceOptions:
    return commands.SourceOptions(
        bag=args.bag,
        video=args.video,
        live=args.live,
        calib=args.calib,
        rate=args.rate,
        loop=args.loop,
        fps=args.fps,
    )


def dispatch(args: argparse.Namespace, student_args: tuple[str, ...] = ()) -> int:
    if args.command == "info":
        return commands.info(args.bag)
    if args.command == "play":
        return commands.play(args.bag, rate=args.rate, loop=args.loop, start_s=args.start)
    if args.command == "kitti2bag":
        return commands.kitti2bag(args.seq_dir, args.out_bag, frames=args.frames)
    if args.command == "run":
        return commands.run(
            args.file,
            _source_options(args),
            student_args=student_args,
            lockstep=args.lockstep,
            out=args.out,
            gui=not args.no_gui,
            host=args.host,
            port=args.port,
            reload=not args.no_reload,
            wait=not args.no_wait,
        )
    if args.command == "serve":
        return commands.run(
            None, _source_options(args), gui=True, host=args.host, port=args.port, wait=not args.no_wait
        )
    if args.command == "eval":
        return commands.evaluate(
            args.bag,
            solution=args.solution or REFERENCE,
            scale=args.scale,
            calib=args.calib,
            frames=args.frames,
            json_out=args.json_out,
            out=args.out,
            frame_timeout_s=args.frame_timeout,
            record_out=args.record_json,
        )
    if args.command == "grade":
        return commands.grade(
            args.solutions,
            args.bags,
            scale=args.scale,
            calib=args.calib,
            frames=args.frames,
            jobs=args.jobs,
            timeout_s=args.timeout,
            frame_timeout_s=args.frame_timeout,
            out=args.out,
        )
    if args.command == "demo":
        return commands.demo(gui=not args.no_gui, host=args.host, port=args.port)
    raise AssertionError(args.command)


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # SIGTERM cleans up like Ctrl-C: no student process left behind


def main(argv: Sequence[str] | None = None) -> int:
    """``visual-odom ...``; with ``run``, what follows ``--`` goes to the student's file."""
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="[visual-odom] %(message)s", stream=sys.stderr)
    try:
        if argv[:1] == ["odometer"]:  # the node parses its own flags and --ros-args
            return commands.odometer(argv[1:])
        student_args: tuple[str, ...] = ()
        if "--" in argv:
            split = argv.index("--")
            argv, student_args = argv[:split], tuple(argv[split + 1 :])
        args = build_parser().parse_args(argv)
        configure_middleware(getattr(args, "discovery", None))
        signal.signal(signal.SIGTERM, _terminate)
        return dispatch(args, student_args)
    except VisualOdomError as err:
        print(f"visual-odom: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def entry_point() -> None:
    """The ``visual-odom`` console script."""
    exit_process(main())


if __name__ == "__main__":
    entry_point()
