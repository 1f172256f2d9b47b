"""Progress of long commands (``kitti2bag``, ``eval``, ``grade``): a rich bar on a terminal,
plain lines when the output is not one (CI logs, or ``grade`` reading an ``eval`` it runs).

Plain lines look like ``[visual-odom] eval: 120/300 frames (40 %)`` and come at every tenth of
the total (and at the end), so a log stays short; ``grade`` parses them (``PLAIN_LINE``).
"""

from __future__ import annotations

import re
import sys
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import TextIO

PLAIN_LINE = re.compile(r"^\[visual-odom\] (?P<label>[\w-]+): (?P<done>\d+)/(?P<total>\d+) (?P<unit>\w+)")
"""What a plain progress line starts with."""


class Progress:
    """``with Progress("eval", 300, "frames") as bar: bar.update(k)``; ``poll`` (optional) is
    called on a thread of its own every ``interval_s`` and its value shown."""

    def __init__(
        self,
        label: str,
        total: int | None,
        unit: str,
        *,
        poll: Callable[[], int] | None = None,
        describe: Callable[[], str] | None = None,
        interval_s: float = 0.2,
        stream: TextIO | None = None,
        terminal: bool | None = None,
    ) -> None:
        self.label, self.total, self.unit = label, total, unit
        self._stream = stream if stream is not None else sys.stderr
        self._terminal = self._stream.isatty() if terminal is None else terminal
        self._poll, self._describe, self._interval_s = poll, describe, interval_s
        self._done = 0
        self._started = time.monotonic()
        self._detail = ""
        self._last_tenth = -1
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._rich: object | None = None
        self._task: object | None = None
        self._lock = threading.Lock()

    def __enter__(self) -> Progress:
        self._started = time.monotonic()
        if self._terminal:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                TextColumn,
                TimeElapsedColumn,
            )
            from rich.progress import Progress as RichProgress

            rich = RichProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(self.unit),
                TimeElapsedColumn(),
                TextColumn("ETA {task.fields[eta]}"),
                TextColumn("{task.fields[detail]}"),
                console=Console(file=self._stream),
                transient=False,
            )
            rich.start()
            self._task = rich.add_task(self.label, total=self.total, detail="", eta="-")
            self._rich = rich
        if self._poll is not None or self._describe is not None:
            self._thread = threading.Thread(target=self._polling, name=f"progress-{self.label}", daemon=True)
            self._thread.start()
        return self

    @property
    def terminal(self) -> bool:
        """A bar on a terminal (else plain lines)."""
        return self._terminal

    def _polling(self) -> None:
        while not self._stop.wait(self._interval_s):
            detail = self._describe() if self._describe is not None else None
            self.update(self._poll() if self._poll is not None else self._done, detail)

    def update(self, done: int, detail: str | None = None, total: int | None = None) -> None:
        with self._lock:
            self._done = done
            if total is not None and total != self.total:
                self.total = total
                if self._rich is not None:
                    self._rich.update(self._task, total=total)  # type: ignore[attr-defined]
            if detail is not None:
                self._detail = detail
            if self._rich is not None:
                left = eta_s(self._started, done, self.total) if self.total else None
                eta = "-" if left is None else f"{left:.0f} s"
                self._rich.update(self._task, completed=done, detail=self._detail, eta=eta)  # type: ignore[attr-defined]
                return
            if not self.total:
                return
            tenth = min(10, done * 10 // self.total)
            if tenth > self._last_tenth:
                self._last_tenth = tenth
                self._line()

    def _line(self) -> None:
        percent = 100 * self._done // self.total if self.total else 0
        going = bool(self.total) and self._done < (self.total or 0)
        left = eta_s(self._started, self._done, self.total or 0) if going else None
        eta = f", ETA {left:.0f} s" if left is not None else ""
        extra = f"; {self._detail}" if self._detail else ""
        print(
            f"[visual-odom] {self.label}: {self._done}/{self.total} {self.unit} ({percent} %{eta}){extra}",
            file=self._stream,
            flush=True,
        )

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
            if self._poll is not None and kind is None:
                self.update(self._poll())
        if self._rich is not None:
            self._rich.stop()  # type: ignore[attr-defined]


def eta_s(started: float, done: int, total: int) -> float | None:
    """Seconds left at the pace so far; None before anything is done."""
    if done <= 0:
        return None
    return (time.monotonic() - started) / done * (total - done)
