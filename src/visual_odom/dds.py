"""Middleware set-up that every visual_odom process does before ``rclpy.init``."""

from __future__ import annotations

import atexit
import os
import sys
from pathlib import Path

PROFILE_FILE = Path(__file__).with_name("fastdds_profile.xml")


def configure_middleware() -> None:
    """Select Fast DDS with the project's shared-memory profile, unless the user chose otherwise.

    Only defaults are set, so a user's own profile file or ``RMW_IMPLEMENTATION`` wins. Child processes inherit the same settings.
    """
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Fast DDS 2.x (Jazzy's) reads the FASTRTPS_ name, 3.x the FASTDDS_ one.
    profile = os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE") or os.environ.get(
        "FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE_FILE)
    )
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = profile


def exit_process(code: int) -> None:
    """End a process that used rclpy: atexit handlers run, interpreter finalization does not.

    Fast DDS threads torn down during finalization sometimes abort the process ("terminate
    called without an active exception", exit code -6), which would hide the real exit code.
    """
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
