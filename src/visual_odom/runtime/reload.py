"""Reload on save: watch the student's file and call back once a change has settled."""

from __future__ import annotations

import hashlib
import logging
import threading
from collections.abc import Callable
from pathlib import Path

log = logging.getLogger(__name__)

POLL_S = 0.2
"""How often the file is looked at: a stat per period, nothing read unless it changed."""
SETTLE_S = 0.4
"""A change counts once the file has stayed the same this long (an editor's save can be a
truncate, a write and a rename; a formatter on save writes twice)."""


def _signature(path: Path) -> tuple[int, int, int] | None:
    try:
        stat = path.stat()
    except OSError:
        return None  # mid-rename, or removed: wait for it to come back
    return stat.st_mtime_ns, stat.st_size, stat.st_ino


def _digest(path: Path) -> bytes | None:
    try:
        return hashlib.sha256(path.read_bytes()).digest()
    except OSError:
        return None


class FileWatcher:
    """Calls ``on_change`` (on its own thread) after each settled change of ``path``'s content.

    A touch that leaves the content as it was is no change. Polling a single file costs a stat
    per period, and needs no inotify support from the file system (network homes, containers)."""

    def __init__(self, path: Path, on_change: Callable[[], None]) -> None:
        self.path = path
        self._on_change = on_change
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="reload-on-save", daemon=True)
        self._signature = _signature(path)
        self._digest = _digest(path)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)

    def _run(self) -> None:
        while not self._stop.wait(POLL_S):
            signature = _signature(self.path)
            if signature is None or signature == self._signature:
                continue
            # changed: wait until it stays the same for SETTLE_S
            while not self._stop.wait(SETTLE_S):
                settled = _signature(self.path)
                if settled == signature:
                    break
                signature = settled
            if self._stop.is_set():
                return
            self._signature = signature
            digest = _digest(self.path)
            if digest is None or digest == self._digest:
                continue
            self._digest = digest
            try:
                self._on_change()
            except Exception:  # a failed run must not end the watching: say so and go on
                log.exception("reload of %s failed", self.path.name)
