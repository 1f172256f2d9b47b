"""Middleware set-up that every visual_odom process does before ``rclpy.init``."""

from __future__ import annotations

import atexit
import fcntl
import os
import sys
import time
from pathlib import Path

PROFILE_FILE = Path(__file__).with_name("fastdds_profile.xml")


def configure_middleware() -> None:
    """Select Fast DDS with the project's shared-memory profile, unless the user chose otherwise.

    Only defaults are set, so a user's own profile file or ``RMW_IMPLEMENTATION`` wins. Child
    processes inherit the same settings.
    """
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Fast DDS 2.x (Jazzy's) reads the FASTRTPS_ name, 3.x the FASTDDS_ one.
    profile = os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE") or os.environ.get(
        "FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE_FILE)
    )
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    remove_stale_shared_memory()


SHM_DIR = Path("/dev/shm")
_STALE_AFTER_S = 30.0


def remove_stale_shared_memory() -> int:
    """Delete the Fast DDS shared-memory files that processes gone without cleaning up (killed,
    crashed) left behind: each holds its segment (32 MB) of RAM until removed. A file is stale when no process
    holds the lock on its ``_el`` companion and it is older than a start-up; returns how many
    segments were removed."""
    removed = 0
    now = time.time()
    for lock_file in SHM_DIR.glob("fastrtps_*_el"):
        try:
            if now - lock_file.stat().st_mtime < _STALE_AFTER_S:
                continue
            fd = os.open(lock_file, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a live owner holds it
        except OSError:
            os.close(fd)
            continue
        try:
            name = lock_file.name[: -len("_el")]
            for stale in (SHM_DIR / name, lock_file, SHM_DIR / f"sem.{name}_mutex"):
                stale.unlink(missing_ok=True)
            removed += 1
        finally:
            os.close(fd)
    return removed


def exit_process(code: int) -> None:
    """End a process that used rclpy: atexit handlers run, interpreter finalization does not.

    Fast DDS threads torn down during finalization sometimes abort the process ("terminate
    called without an active exception", exit code -6), which would hide the real exit code.
    """
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
