"""``visual-odom grade``: every solution on every bag, as ``eval`` runs them, in parallel.

Each run is one ``visual-odom eval`` child process, which takes a ROS_DOMAIN_ID of its own as
every ``eval`` does (``bus.dds.private_domain``: probed for anyone else's nodes, then held by a lock
file for the run's length, so two runs on one machine never share one). A run that crashes, hangs, publishes
nothing or part of the frames gets a row saying so; it never stops the others. Interrupting the
grade (Ctrl-C, SIGTERM) stops every child with SIGTERM, which ends its student process and frees
its shared memory as ``eval`` does on Ctrl-C.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, NamedTuple

from ..bus.dds import remove_stale_shared_memory
from ..progress import PLAIN_LINE
from .scoring import DEVKIT_KEYS, METRIC_KEYS
from .solutions import Solution

STOP_GRACE_S = 15.0
"""After SIGTERM, how long a run may take to stop its student before it is killed."""
DEFAULT_TIMEOUT_S = 300.0

RUN_FILES = (
    "report.png",
    "report.svg",
    "estimated.tum",
    "groundtruth.tum",
    "estimated.kitti",
    "groundtruth.kitti",
    "output.log",
)
"""What a run's folder may hold, as the HTML links them."""


class RunRecord(NamedTuple):
    """What an ``eval`` child tells ``grade`` about its run (``record.json``)."""

    metrics: dict[str, float | int | None]
    devkit: dict[str, float | str | None]
    scale: str
    student_state: str
    """``running`` (stopped by eval at the end), ``exited`` or ``crashed``."""
    exit_code: int | None
    first_missing_frame: int | None
    """Index of the first frame (in the order sent) without an estimate; None: every one has one."""
    last_output_line: str | None
    """The student's last line of output (for a crash: the exception's last line)."""
    gave_up: bool
    """No estimate ever came, and eval stopped waiting."""
    domain_id: int
    """The ROS_DOMAIN_ID the run had."""


class Job(NamedTuple):
    solution: Solution
    bag: Path
    bag_name: str
    frames: int
    """Frames the run will send."""
    run_dir: Path


class Outcome(NamedTuple):
    """What happened to a child, as the grader saw it."""

    returncode: int | None
    timed_out: bool
    frames_done: int
    error_line: str | None
    """The child's last ``visual-odom: error: …`` line, if it printed one."""


def status_of(record: RunRecord | None, outcome: Outcome, frames_total: int, timeout_s: float) -> str:
    """One short line: ok; crashed at frame k: …; timed out …; published nothing; k of N frames."""
    if outcome.timed_out:
        return f"timed out after {timeout_s:g} s ({outcome.frames_done} of {frames_total} frames sent)"
    if record is None:
        if outcome.error_line:
            return f"error: {outcome.error_line.removeprefix('visual-odom: error: ')}"
        return f"error: eval ended with exit code {outcome.returncode} and no result"
    estimated = int(record.metrics.get("frames_estimated") or 0)
    total = int(record.metrics.get("frames_total") or frames_total)
    if record.student_state == "crashed":
        frame = record.first_missing_frame if record.first_missing_frame is not None else total
        where = f"at frame {frame}" if frame < total else "after the last frame"
        return f"crashed {where}: {record.last_output_line or f'exit code {record.exit_code}'}"
    if record.gave_up or estimated == 0:
        return "published nothing"
    if estimated < total:
        return f"{estimated} of {total} frames"
    return "ok"


COLUMNS = ("solution", "bag", "status", *METRIC_KEYS, *DEVKIT_KEYS, "scale", "domain_id", "run")
"""The columns of ``results.csv`` and of the HTML table, in order."""


def row_of(
    job: Job, record: RunRecord | None, outcome: Outcome, timeout_s: float, out: Path
) -> dict[str, object]:
    row: dict[str, object] = {key: None for key in COLUMNS}
    row.update(
        solution=job.solution.name, bag=job.bag_name, status=status_of(record, outcome, job.frames, timeout_s)
    )
    if record is not None:
        row.update(record.metrics)
        row.update(record.devkit)
        row["scale"] = record.scale
        row["domain_id"] = record.domain_id
    row["run"] = job.run_dir.relative_to(out).as_posix()
    return row


def sort_key(row: dict[str, object]) -> tuple[int, float, str, str]:
    """Leaderboard order: runs that ended ``ok`` first, then by ATE Sim(3); then names."""
    ate = row.get("ate_sim3_rmse_m")
    return (
        0 if row["status"] == "ok" else 1,
        float(ate) if isinstance(ate, (int, float)) else float("inf"),
        str(row["solution"]),
        str(row["bag"]),
    )


# --- running one job
def _end_with_parent() -> None:
    """In the child: SIGTERM when the grader dies, even by SIGKILL (Linux's PR_SET_PDEATHSIG)."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)


class Runner:
    """Runs jobs as ``eval`` children, at most ``jobs`` at a time; ``stop_all`` ends them."""

    def __init__(self, eval_args: Sequence[str], timeout_s: float, out: Path) -> None:
        self._eval_args = list(eval_args)
        self.timeout_s = timeout_s
        self.out = out
        self._children: dict[int, subprocess.Popen[bytes]] = {}
        self._children_lock = threading.Lock()
        self.stopping = threading.Event()
        self.frames_done: dict[Job, int] = {}
        """Frames sent so far by each running job (from the child's progress lines)."""

    def run(self, job: Job) -> dict[str, object]:
        job.run_dir.mkdir(parents=True, exist_ok=True)
        record_path = job.run_dir / "record.json"
        record_path.unlink(missing_ok=True)
        outcome = self._run_child(job, record_path)
        record = None
        if record_path.is_file():
            data = json.loads(record_path.read_text())
            record = RunRecord(**data)
        return row_of(job, record, outcome, self.timeout_s, self.out)

    def _run_child(self, job: Job, record_path: Path) -> Outcome:
        command = [
            sys.executable,
            "-m",
            "visual_odom.cli",
            "eval",
            str(job.bag),
            "--solution",
            str(job.solution.path),
            *self._eval_args,
            "--json",
            str(job.run_dir / "metrics.json"),
            "--out",
            str(job.run_dir),
            "--record-json",
            str(record_path),
        ]
        env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        env.pop("COLUMNS", None)
        self.frames_done[job] = 0
        error_line: list[str] = []
        with open(job.run_dir / "output.log", "wb") as log_file:
            with self._children_lock:  # stop_all sees every child started, or none starts
                if self.stopping.is_set():
                    raise KeyboardInterrupt
                started = time.time()
                child = subprocess.Popen(
                    command,
                    stdin=subprocess.DEVNULL,
                    stdout=log_file,
                    stderr=subprocess.PIPE,
                    env=env,
                    start_new_session=True,  # signals reach it from us only: Ctrl-C is ours to hand on
                    preexec_fn=_end_with_parent,  # noqa: PLW1509 (prctl only)
                )
                self._children[child.pid] = child
            reader = threading.Thread(
                target=self._read_stderr, args=(child.stderr, job, log_file, error_line), daemon=True
            )
            reader.start()
            timed_out = False
            try:
                child.wait(timeout=self.timeout_s)
            except subprocess.TimeoutExpired:
                timed_out = not self.stopping.is_set()
                self._stop(child)
            reader.join(timeout=5)
            with self._children_lock:
                self._children.pop(child.pid, None)
        remove_stale_shared_memory(created_since=started)  # what a run killed on its timeout left
        if self.stopping.is_set():
            raise KeyboardInterrupt
        frames_done = self.frames_done.pop(job, 0)
        return Outcome(child.returncode, timed_out, frames_done, error_line[-1] if error_line else None)

    def _read_stderr(
        self, stream: IO[bytes] | None, job: Job, log_file: IO[bytes], error_line: list[str]
    ) -> None:
        assert stream is not None
        for raw in stream:
            log_file.write(raw)
            line = raw.decode(errors="replace").rstrip("\n")
            match = PLAIN_LINE.match(line)
            if match and match["label"] == "eval":
                self.frames_done[job] = int(match["done"])
            elif line.startswith("visual-odom: error: "):
                error_line.append(line)
        log_file.flush()

    def _stop(self, child: subprocess.Popen[bytes]) -> None:
        """SIGTERM (eval stops its student and frees its shared memory), then SIGKILL."""
        try:
            os.killpg(child.pid, signal.SIGTERM)
            child.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
        except ProcessLookupError:
            child.wait()

    def stop_all(self) -> None:
        with self._children_lock:
            self.stopping.set()
            children = list(self._children.values())
        threads = [threading.Thread(target=self._stop, args=(c,)) for c in children]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()


def run_jobs(
    jobs: Sequence[Job],
    runner: Runner,
    parallel: int,
    on_done: Callable[[Job, dict[str, object]], None],
) -> list[dict[str, object]]:
    """Every job, ``parallel`` at a time; Ctrl-C (KeyboardInterrupt) stops all and re-raises."""
    pending = list(jobs)
    rows: list[dict[str, object]] = []
    lock = threading.Lock()
    failures: list[BaseException] = []

    def worker() -> None:
        while not runner.stopping.is_set():
            with lock:
                if not pending:
                    return
                job = pending.pop(0)
            try:
                row = runner.run(job)
            except KeyboardInterrupt:
                return
            except BaseException as err:  # surfaced in the main thread below
                failures.append(err)
                runner.stopping.set()
                return
            with lock:
                rows.append(row)
                on_done(job, row)

    threads = [
        threading.Thread(target=worker, name=f"grade-{k}", daemon=True) for k in range(max(1, parallel))
    ]
    for thread in threads:
        thread.start()
    try:
        for thread in threads:
            while thread.is_alive():
                thread.join(timeout=0.2)  # a bounded join lets Ctrl-C reach this thread
    except KeyboardInterrupt:
        runner.stop_all()
        for thread in threads:
            thread.join(timeout=STOP_GRACE_S + 5)
        raise
    if failures:
        runner.stop_all()
        raise failures[0]
    return rows
