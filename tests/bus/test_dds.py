"""Stale Fast DDS shared memory (from killed processes) is removed; live segments are kept."""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from visual_odom.bus import dds


def _segment(name: str, age_s: float) -> tuple[Path, Path]:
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
        assert not any(p.exists() for p in stale)
        assert all(p.exists() for p in (*fresh, *live))
    finally:
        os.close(fd)
        for path in (*fresh, *live):
            path.unlink(missing_ok=True)


def test_a_process_that_just_ended_has_its_unlocked_segments_removed() -> None:
    tag = f"{os.getpid():x}"
    since = time.time() - 5  # the process started 5 s ago
    its_own = _segment(f"fastrtps_testended{tag}", age_s=2)
    older = _segment(f"fastrtps_testolder{tag}", age_s=10)  # made before it: someone else's, not yet stale
    # As if being made (dated ahead): its participant may be about to lock it.
    brand_new = _segment(f"fastrtps_testnew{tag}", age_s=-60)
    live = _segment(f"fastrtps_testlivenew{tag}", age_s=2)
    fd = os.open(live[1], os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        assert dds.remove_stale_shared_memory(created_since=since) >= 1
        assert not any(p.exists() for p in its_own)
        assert all(p.exists() for p in (*older, *brand_new, *live))
    finally:
        os.close(fd)
        for path in (*older, *brand_new, *live):
            path.unlink(missing_ok=True)


def test_port_files_whose_lock_file_is_gone_are_removed() -> None:
    tag = f"{os.getpid():x}"
    orphan = dds.SHM_DIR / f"fastrtps_port9{tag}"
    mutex = dds.SHM_DIR / f"sem.fastrtps_port9{tag}_mutex"
    fresh = dds.SHM_DIR / f"fastrtps_port8{tag}"
    old = time.time() - 120
    for path in (orphan, mutex, fresh):
        path.write_bytes(b"\0" * 16)
    for path in (orphan, mutex):
        os.utime(path, (old, old))
    try:
        assert dds.remove_stale_shared_memory() >= 1
        assert not orphan.exists() and not mutex.exists()
        assert fresh.exists()  # a participant may be creating its lock file right now
    finally:
        for path in (orphan, mutex, fresh):
            path.unlink(missing_ok=True)


def test_discovery_stays_on_this_host_unless_asked(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.delenv(dds.DISCOVERY_ENV, raising=False)
    dds.configure_middleware()
    assert os.environ[dds.DISCOVERY_ENV] == "LOCALHOST"
    monkeypatch.setenv(dds.DISCOVERY_ENV, "SUBNET")  # the user's own choice wins
    dds.configure_middleware()
    assert os.environ[dds.DISCOVERY_ENV] == "SUBNET"
    dds.configure_middleware("localhost")
    assert os.environ[dds.DISCOVERY_ENV] == "LOCALHOST"
    dds.configure_middleware("subnet")
    assert os.environ[dds.DISCOVERY_ENV] == "SUBNET"
    monkeypatch.setenv(dds.DISCOVERY_ENV, "LOCALHOST")


def test_a_private_domain_is_free_and_held() -> None:
    domain = dds.private_domain()
    assert domain in dds.PRIVATE_DOMAINS and not dds.domain_in_use(domain)
    assert dds.private_domain() != domain  # held by this process: not handed out twice
    assert dds.claim_domain(domain, "private")  # ours already


def test_a_domain_with_someone_on_it_is_in_use_until_they_leave() -> None:
    import rclpy
    from rclpy.context import Context

    own = int(os.environ["ROS_DOMAIN_ID"])
    busy = next(d for d in range(60, 101) if d != own and not dds.domain_in_use(d))
    context = Context()
    rclpy.init(context=context, domain_id=busy)
    node = rclpy.create_node("someone_else", context=context)
    try:
        assert dds.domain_in_use(busy)
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        context.try_shutdown()
        context.destroy()
    assert not dds.domain_in_use(busy)
