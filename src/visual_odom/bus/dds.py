"""Middleware set-up that every visual_odom process does before ``rclpy.init``."""

from __future__ import annotations

import atexit
import fcntl
import os
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Literal

from ..errors import VisualOdomError

PROFILE_FILE = Path(__file__).with_name("fastdds_profile.xml")

DISCOVERY_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
Discovery = Literal["localhost", "subnet"]
"""How far ROS 2 discovery reaches: this host only (the default), or the local network."""


def configure_middleware(discovery: Discovery | None = None) -> None:
    """Select Fast DDS with the project's shared-memory profile, unless the user chose otherwise.

    Only defaults are set, so a user's own profile file, ``RMW_IMPLEMENTATION`` or
    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` wins. Discovery stays on this host unless ``discovery``
    is ``subnet`` or the user set the range: Fast DDS otherwise announces every participant
    (and so every student's camera stream) to the whole LAN. Child processes inherit the same
    settings.
    """
    if discovery == "subnet":
        os.environ[DISCOVERY_ENV] = "SUBNET"
    elif discovery == "localhost":
        os.environ[DISCOVERY_ENV] = "LOCALHOST"
    else:
        os.environ.setdefault(DISCOVERY_ENV, "LOCALHOST")
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Fast DDS 2.x (Jazzy's) reads the FASTRTPS_ name, 3.x the FASTDDS_ one.
    profile = os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE") or os.environ.get(
        "FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE_FILE)
    )
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    if profile == str(PROFILE_FILE):
        # rmw_fastrtps takes the history memory policy from the XML only when asked to (see the profile).
        os.environ.setdefault("RMW_FASTRTPS_USE_QOS_FROM_XML", "1")
    remove_stale_shared_memory()


SHM_DIR = Path("/dev/shm")
_STALE_AFTER_S = 30.0
_LOCKED_WITHIN_S = 0.1
"""A participant locks the ``_el`` file it has just made at once: in 40 start-ups watched through
``/proc/locks``, every lock file was held when first seen (polled every millisecond)."""


def remove_stale_shared_memory(created_since: float | None = None) -> int:
    """Delete the Fast DDS shared-memory files that processes gone without cleaning up (killed,
    crashed) left behind: each holds its segment (32 MB) of RAM until removed. A file is stale when no process
    holds the lock on its ``_el`` companion and it is older than a start-up or, given
    ``created_since`` (a ``time.time()``), made since then: any process's, not only the caller's
    children's, which is safe because a live participant holds its lock from the moment it
    makes the file, so an unlocked one belongs to a process that is gone. Also (port files seen
    here: ``fastrtps_port7411`` with no ``_el`` beside it) when its companion is gone. Returns
    how many segments were removed."""
    removed = _remove_orphans()
    now = time.time()
    for lock_file in SHM_DIR.glob("fastrtps_*_el"):
        try:
            made = lock_file.stat().st_mtime
            recent = created_since is not None and created_since <= made < now - _LOCKED_WITHIN_S
            if now - made < _STALE_AFTER_S and not recent:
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


def _remove_orphans() -> int:
    """Old ``fastrtps_*`` files whose ``_el`` lock file is gone: nobody can own them any more
    (a live participant keeps its ``_el``, and the sweep below removes both together)."""
    removed = 0
    now = time.time()
    for path in SHM_DIR.glob("fastrtps_*"):
        if path.name.endswith("_el") or (SHM_DIR / f"{path.name}_el").exists():
            continue
        try:
            if now - path.stat().st_mtime < _STALE_AFTER_S:
                continue
            path.unlink()
        except OSError:
            continue
        (SHM_DIR / f"sem.{path.name}_mutex").unlink(missing_ok=True)
        removed += 1
    return removed


# Fast DDS's port mapping (RTPS spec defaults): domain d, participant p.
_PORT_BASE, _DOMAIN_GAIN, _PARTICIPANT_GAIN = 7400, 250, 2
MAX_DOMAIN_ID = 232
"""The largest domain whose Fast DDS ports fit in 16 bits."""
PRIVATE_DOMAINS = range(1, 102)
"""Where ``private_domain`` looks: the ids whose ports stay below Linux's ephemeral range (32768
and up)."""
LOCK_DIR = Path(tempfile.gettempdir()) / "visual-odom-domains"
"""Lock files of the domains held by visual-odom processes (each ``eval``, ``grade``'s runs, a
test session)."""
_PARTICIPANTS_CHECKED = 32
"""Participants per domain whose ports ``domain_in_use`` tries: the first ones may have left
while a later one stays."""


def domain_in_use(domain: int) -> bool:
    """Some DDS participant on this host holds one of the first unicast ports of ``domain``.

    Instant and certain, where listening for other nodes took 0.005–3 s (the 3 s when a
    discovery announcement was missed), so a short listen let a busy domain through."""
    for participant in range(_PARTICIPANTS_CHECKED):
        metatraffic = _PORT_BASE + _DOMAIN_GAIN * domain + 10 + _PARTICIPANT_GAIN * participant
        for port in (metatraffic, metatraffic + 1):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                try:
                    probe.bind(("0.0.0.0", port))
                except OSError:
                    return True
    return False


_held_locks: dict[str, int] = {}


def claim_domain(domain: int, purpose: str) -> bool:
    """Hold this host's lock on ``domain`` for ``purpose`` (``runtime``, ``private``) for the
    rest of the process's life; False when another process holds it. Unlike the ROS graph,
    which can take seconds to show a participant, a lock answers at once."""
    name = f"{domain}.lock" if purpose == "private" else f"{purpose}-{domain}.lock"
    if name in _held_locks:
        return True
    try:
        LOCK_DIR.mkdir(exist_ok=True)
        fd = os.open(LOCK_DIR / name, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:  # another user's lock file: the graph check still applies
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    _held_locks[name] = fd
    return True


def private_domain() -> int:
    """A ``ROS_DOMAIN_ID`` nobody on this host uses, reserved for this process's life.

    A domain counts as free when no participant holds its ports and no other visual-odom
    process holds its lock (two evals starting together would otherwise pick the same)."""
    own = os.environ.get("ROS_DOMAIN_ID", "0")
    count = len(PRIVATE_DOMAINS)
    first = os.getpid() % count
    for k in range(count):
        domain = PRIVATE_DOMAINS[(first + k) % count]
        taken = f"{domain}.lock" in _held_locks or str(domain) == own  # ours already, or the user's
        if not taken and not domain_in_use(domain) and claim_domain(domain, "private"):
            return domain
    raise VisualOdomError(
        f"no free ROS_DOMAIN_ID between {PRIVATE_DOMAINS[0]} and {PRIVATE_DOMAINS[-1]} on this host; "
        "stop some ROS 2 processes and try again"
    )


def exit_process(code: int) -> None:
    """End a process that used rclpy: atexit handlers run, interpreter finalization does not.

    Fast DDS threads torn down during finalization sometimes abort the process ("terminate
    called without an active exception", exit code -6), which would hide the real exit code.
    """
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
