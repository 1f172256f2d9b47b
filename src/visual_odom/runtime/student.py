"""The student's file, run in its own process: output streamed, crashes contained."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import IO

from .. import cpp
from ..bus.dds import remove_stale_shared_memory
from ..errors import StudentCodeError
from .controls import StudentState, StudentStatus
from .student_main import EXIT_REPORT_ENV, RUNTIME_PID_ENV

_STOP_GRACE_S = 5.0
MAX_LINE_CHARS = 2000
"""A longer line of the student's output is cut here and ends with "…": a print without
newlines at 5 MB/s grew the runtime by 250 MB (and the page by as much) before this."""


def check_student_file(path: str | Path, *, build_cpp: bool = True) -> Path:
    """The student's file, resolved, once it exists and compiles; else one clear error.

    A C++ file is compiled (or found in the build cache) unless ``build_cpp`` is false: with the
    viewer, its compiler errors go to the console when the runtime starts it, and the runtime serves on.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise StudentCodeError(
            f"student file {path} does not exist; give the path of your exercise .py or .cpp file"
        )
    if cpp.is_cpp(path):
        if build_cpp:
            cpp.build_student(path)
        return path
    try:
        compile(path.read_bytes(), str(path), "exec")
    except SyntaxError as err:
        raise StudentCodeError(
            f"{path.name}:{err.lineno}: SyntaxError: {err.msg}; fix the file and run again"
        ) from err
    return path


def bounded_lines(stream: IO[str], limit: int = MAX_LINE_CHARS) -> Iterator[str]:
    """The stream's lines without their newline, each cut to ``limit`` characters plus "…";
    never more than ``limit + 1`` characters in memory, however long a line is."""
    cutting = False
    while chunk := stream.readline(limit + 1):
        ended = chunk.endswith("\n")
        if cutting:  # the rest of a line already shown
            cutting = not ended
            continue
        text = chunk[:-1] if ended else chunk
        if len(text) > limit:
            yield text[:limit] + "…"
            cutting = not ended
        else:
            yield text


class StudentProcess:
    """One run of the student's file at a time; ``restart`` re-reads it from disk."""

    def __init__(
        self,
        path: Path,
        on_line: Callable[[str], None],
        on_exit: Callable[[StudentStatus], None] | None = None,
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
        self._build_failed = False
        """The last start found a C++ file that does not compile (its errors went to the console)."""
        self._lock = threading.Lock()
        self._stopped_by_us: set[int] = set()
        """PIDs of the runs we stopped: their exit is no crash."""
        self._start_error: str | None = None
        """Why the last start failed (the file is missing or does not compile); None after a start."""
        self._reports = Path(tempfile.mkdtemp(prefix="visual-odom-student-"))
        """Private folder where each run's crash summary lands (``student_main`` writes it)."""
        self._runs = 0
        self._report: Path | None = None
        self.exited_at: float | None = None
        """``time.monotonic()`` of the last exit, while what it published may still be in flight."""
        self._first_started_at: float | None = None
        """``time.time()`` of the first run: the shared memory made since then may be the runs'."""
        self._launcher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="student-launcher")
        """Makes every run's process, on its one thread, which lives until ``close`` (an idle
        worker is kept, not retired). A student ends itself when the thread that made it ends
        (Linux's PR_SET_PDEATHSIG follows the parent thread, not the process: ``student_main``,
        ``cpp/support/rclcpp.cpp``), so runs started from a short-lived thread (the viewer's upload)
        were stopped a moment after their start, often during their imports."""
        self._closed = False

    def start(self) -> None:
        """Start a run of the file as it is on disk now; ``StudentCodeError`` (and the state
        "could not start") when it is missing or does not compile."""
        with self._lock:
            if self._closed:  # the runtime is closing: no run to start
                return
            self._start_error = None
            self.exited_at = None
            if cpp.is_cpp(self.path):
                command = self._build_cpp()
                if command is None:
                    return
            else:
                try:
                    check_student_file(self.path)
                except StudentCodeError as err:
                    self._start_error = str(err).split("; ")[0]  # what is wrong; the caller says what to do
                    self._process = None
                    raise
                module = "visual_odom.runtime.student_main"
                command = [sys.executable, "-u", "-m", module, str(self.path), *self.args]
            self._runs += 1
            report = self._report = self._reports / f"run{self._runs}.txt"
            if self._first_started_at is None:
                self._first_started_at = time.time()
            env = {**os.environ, **self.env, RUNTIME_PID_ENV: str(os.getpid()), EXIT_REPORT_ENV: str(report)}
            self._process = self._launcher.submit(
                subprocess.Popen,
                command,
                cwd=self.path.parent,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                errors="replace",  # a stray non-UTF-8 byte must not stop the console
                bufsize=1,
                start_new_session=True,  # its own process group: stopped as a whole, no orphans
            ).result()
            pump = threading.Thread(
                target=self._pump, args=(self._process,), name="student-output", daemon=True
            )
            pump.start()

    def _build_cpp(self) -> list[str] | None:
        """Compile the C++ file (or take it from the cache); None when it does not compile."""
        self._build_failed = False
        try:
            build = cpp.build_student(self.path, self._on_line)
        except StudentCodeError as err:
            self._on_line(f"visual-odom: {err}")
            self._build_failed = True
            self._start_error = str(err).split("; ")[0]
            self._process = None
            self.exited_at = time.monotonic()
            if self._on_exit is not None:
                self._on_exit(self.status())
            return None
        if build.cached:
            self._on_line(f"visual-odom: {self.path.name} unchanged: using its cached build")
        return [str(build.executable), *self.args]

    def _pump(self, process: subprocess.Popen[str]) -> None:
        assert process.stdout is not None
        for line in bounded_lines(process.stdout):
            self._on_line(line)
        process.wait()
        if process is not self._process:  # an earlier run, replaced by a restart
            return
        self.exited_at = time.monotonic()
        if self._on_exit is not None and process.pid not in self._stopped_by_us:
            self._on_exit(self.status())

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

    def close(self) -> None:
        """Stop the run and remove the private folder, and the Fast DDS segments (32 MB each)
        that a run killed, or crashed in C++, left in /dev/shm (``remove_stale_shared_memory``
        with the first run's start). Once, when the runtime closes (an eval, a run of grade, the
        viewer's Ctrl-C), not at each restart: a process that starts sweeps on its own, and
        until we close, our writers may still send to the ended run's ports."""
        self.stop()
        with self._lock:
            self._closed = True
            self._launcher.shutdown(wait=False)
        shutil.rmtree(self._reports, ignore_errors=True)
        if self._first_started_at is not None:
            remove_stale_shared_memory(created_since=self._first_started_at)

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def status(self) -> StudentStatus:
        process, path = self._process, str(self.path)
        if process is None:
            if self._start_error is not None:  # a SyntaxError, or a C++ file that does not build
                return StudentStatus("could not start", None, path, self._start_error)
            return StudentStatus("none", None, path)
        code = process.poll()
        if code is None:
            return StudentStatus("running", None, path)
        if process.pid in self._stopped_by_us:
            return StudentStatus("stopped", code, path)
        if code == 0:
            return StudentStatus("finished", 0, path)
        state: StudentState = "crashed"
        return StudentStatus(state, code, path, self._crash_summary())

    def _crash_summary(self) -> str | None:
        """The one line ``student_main`` left about the crash; None (a signal, an ``exit(3)``)."""
        try:
            return (self._report.read_text().strip() or None) if self._report is not None else None
        except OSError:
            return None


def _signal_group(process: subprocess.Popen[str], signum: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signum)
