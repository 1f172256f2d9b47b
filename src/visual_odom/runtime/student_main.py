"""Entry point of the student's process: run the file as ``__main__`` from its own folder."""

from __future__ import annotations

import ctypes
import os
import runpy
import signal
import sys
import traceback
from pathlib import Path
from types import TracebackType

from ..bus.dds import exit_process

RUNTIME_PID_ENV = "VISUAL_ODOM_RUNTIME_PID"
"""The runtime's PID, which the student's process must not outlive."""
EXIT_REPORT_ENV = "VISUAL_ODOM_EXIT_REPORT"
"""A file where a crash leaves its one-line summary (``ZeroDivisionError: bug (my.py:14)``)."""


def end_with_runtime() -> None:
    """SIGTERM when the runtime dies, even by SIGKILL, so no student process outlives it
    (Linux's PR_SET_PDEATHSIG). Set here rather than in a ``preexec_fn``, which is unsafe while the
    runtime's threads run; a runtime gone before this line is caught by the parent check."""
    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)
    runtime_pid = os.environ.get(RUNTIME_PID_ENV)
    if runtime_pid is not None and os.getppid() != int(runtime_pid):
        os.kill(os.getpid(), signal.SIGTERM)


def crash_summary(err: BaseException, tb: TracebackType | None, folder: Path) -> str:
    """The exception's last line and where it happened: the innermost frame in a file of the
    student's folder (their file or a module beside it), or the file and line of a SyntaxError."""
    last = traceback.format_exception_only(type(err), err)[-1].strip()
    if isinstance(err, SyntaxError) and err.filename:
        return f"{last} ({Path(err.filename).name}:{err.lineno})"
    where = None
    for frame, line in traceback.walk_tb(tb):
        if Path(frame.f_code.co_filename).resolve().is_relative_to(folder):
            where = f"{Path(frame.f_code.co_filename).name}:{line}"
    return f"{last} ({where})" if where else last


def _report(summary: str) -> None:
    path = os.environ.get(EXIT_REPORT_ENV)
    if path:
        Path(path).write_text(summary + "\n")


def _stopped_by_runtime(signum: int, frame: object) -> None:
    """SIGTERM: the runtime is done with us; the HAL need not wait for its last estimates to
    be acknowledged. That wait raced rclpy's own SIGTERM shut-down and ran out its 2 s in 2 of
    6 stops measured, which was most of an eval's shut-down."""
    if "visual_odom.hal" in sys.modules:  # the student's file uses the HAL (importing it is free now)
        from .. import hal

        hal.stopped_by_runtime = True
    sys.exit(0)


def main() -> int:
    signal.signal(signal.SIGTERM, _stopped_by_runtime)
    end_with_runtime()
    path = Path(sys.argv[1])
    sys.argv = [str(path), *sys.argv[2:]]
    sys.path.insert(0, str(path.parent))
    try:
        runpy.run_path(str(path), run_name="__main__")
    except KeyboardInterrupt:
        return 0
    except SystemExit as exit_:
        return exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    except BaseException as err:  # the student's bug: show their frames, not ours
        tb = err.__traceback__
        while tb is not None and Path(tb.tb_frame.f_code.co_filename).resolve() != path.resolve():
            tb = tb.tb_next
        traceback.print_exception(type(err), err, tb or err.__traceback__, file=sys.stdout)
        sys.stdout.flush()
        _report(crash_summary(err, tb or err.__traceback__, path.resolve().parent))
        return 1
    return 0


if __name__ == "__main__":
    exit_process(main())
