"""The student's file, run in its own process: output streamed, crashes contained."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import StudentCodeError
from .controls import StudentStatus

_STOP_GRACE_S = 5.0


def check_student_file(path: str | Path) -> Path:
    """The student's file, resolved, once it exists and compiles; else one clear error."""
    path = Path(path).resolve()
    if not path.is_file():
        raise StudentCodeError(f"student file {path} does not exist; give the path of your exercise .py file")
    try:
        compile(path.read_bytes(), str(path), "exec")
    except SyntaxError as err:
        raise StudentCodeError(
            f"{path.name}:{err.lineno}: SyntaxError: {err.msg}; fix the file and run again"
        ) from err
    return path


class StudentProcess:
    """One run of the student's file at a time; ``restart`` re-reads it from disk."""

    def __init__(
        self,
        path: Path,
        on_line: Callable[[str], None],
        on_exit: Callable[[int], None] | None = None,
        args: tuple[str, ...] = (),
        env: dict[str, str] | None = None,
    ) -> None:
        self.path = path
        self.args = args
        """Command-line arguments the file sees in ``sys.argv[1:]``."""
        self.env = dict(env or {})
        """Set in its environment on top of ours (which it inherits)."""
        self._on_line = on_line
        self._on_exit = on_exit
        self._process: subprocess.Popen[str] | None = None
        self._lock = threading.Lock()
        self._stopped_by_us: set[int] = set()
        """PIDs of the runs we stopped: their exit is no crash."""
        self.exited_at: float | None = None
        """``time.monotonic()`` of the last exit, while what it published may still be in flight."""

    def start(self) -> None:
        with self._lock:
            check_student_file(self.path)
            self.exited_at = None
            self._process = subprocess.Popen(
                [sys.executable, "-u", "-m", "visual_odom.runtime.student_main", str(self.path), *self.args],
                cwd=self.path.parent,
                env={**os.environ, **self.env},
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                errors="replace",  # a stray non-UTF-8 byte must not stop the console
                bufsize=1,
                start_new_session=True,  # its own process group: stopped as a whole, no orphans
                preexec_fn=_end_with_parent,  # noqa: PLW1509 (one prctl call, no locks taken)
            )
            pump = threading.Thread(
                target=self._pump, args=(self._process,), name="student-output", daemon=True
            )
            pump.start()

    def _pump(self, process: subprocess.Popen[str]) -> None:
        assert process.stdout is not None
        for line in process.stdout:
            self._on_line(line.rstrip("\n"))
        code = process.wait()
        if process is not self._process:  # an earlier run, replaced by a restart
            return
        self.exited_at = time.monotonic()
        if self._on_exit is not None and process.pid not in self._stopped_by_us:
            self._on_exit(code)

    def stop(self) -> None:
        with self._lock:
            process = self._process
            if process is None or process.poll() is not None:
                return
            self._stopped_by_us.add(process.pid)
            _signal_group(process, signal.SIGTERM)
            try:
                process.wait(timeout=_STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                _signal_group(process, signal.SIGKILL)
                process.wait()

    def restart(self) -> None:
        self.stop()
        self.start()

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def status(self) -> StudentStatus:
        process = self._process
        if process is None:
            return StudentStatus("none", None, str(self.path))
        code = process.poll()
        if code is None:
            return StudentStatus("running", None, str(self.path))
        state = "exited" if code == 0 or process.pid in self._stopped_by_us else "crashed"
        return StudentStatus(state, code, str(self.path))


def _end_with_parent() -> None:
    """In the child, before the student's file runs: SIGTERM when the runtime dies, even by
    SIGKILL, so no student process outlives it (Linux's PR_SET_PDEATHSIG)."""
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _signal_group(process: subprocess.Popen[str], signum: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signum)
