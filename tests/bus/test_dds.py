"""Stale Fast DDS shared memory (from killed processes) is removed; live segments are kept."""

from __future__ import annotations

import fcntl
import os
import time

from visual_odom.bus import dds


def _segment(name: str, age_s: float) -> tuple[object, object]:
    segment, lock_file = dds.SHM_DIR / name, dds.SHM_DIR / f"{name}_el"
    segment.write_bytes(b"\0" * 16)
    lock_file.write_bytes(b"")
    old = time.time() - age_s
    for path in (segment, lock_file):
        os.utime(path, (old, old))
    return segment, lock_file


def test_only_unlocked_old_segments_are_removed() -> None:
    tag = f"{os.getpid():x}"
    stale = _segment(f"fastrtps_teststale{tag}", age_s=120)
    fresh = _segment(f"fastrtps_testfresh{tag}", age_s=0)
    live = _segment(f"fastrtps_testlive{tag}", age_s=120)
    fd = os.open(live[1], os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # as a running participant holds it
    try:
        dds.remove_stale_shared_memory()
        assert not any(p.exists() for p in stale)  # type: ignore[attr-defined]
        assert all(p.exists() for p in (*fresh, *live))  # type: ignore[attr-defined]
    finally:
        os.close(fd)
        for path in (*fresh, *live):
            path.unlink(missing_ok=True)  # type: ignore[attr-defined]
