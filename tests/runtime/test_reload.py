"""Reload on save: the file watcher's debounce, on a real file."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from visual_odom.runtime.reload import POLL_S, SETTLE_S, FileWatcher


def test_a_save_is_one_change_once_it_settles_and_a_touch_is_none(tmp_path: Path) -> None:
    path = tmp_path / "exercise.py"
    path.write_text("x = 1\n")
    changes: list[str] = []
    changed = threading.Event()

    def on_change() -> None:
        changes.append(path.read_text())
        changed.set()

    watcher = FileWatcher(path, on_change)
    watcher.start()
    try:
        # an editor's save in steps: truncate, partial write, final write, faster than SETTLE_S
        path.write_text("")
        path.write_text("x = 2\n")
        replacement = tmp_path / ".exercise.py.swp"
        replacement.write_text("x = 3\n")
        os.replace(replacement, path)
        assert changed.wait(timeout=10)
        assert changes == ["x = 3\n"]  # one call, with the settled content
        changed.clear()
        os.utime(path)  # touched, same content: no new run
        assert not changed.wait(timeout=POLL_S * 2 + SETTLE_S * 2)
        path.write_text("x = 4\n")
        assert changed.wait(timeout=10) and changes == ["x = 3\n", "x = 4\n"]
    finally:
        watcher.stop()
