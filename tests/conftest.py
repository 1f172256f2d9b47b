"""Test session set-up: its own ROS_DOMAIN_ID, loopback only, the project's middleware profile."""

from __future__ import annotations

import fcntl
import os
import queue
import re
import site
import socket
import subprocess
import sys
import sysconfig
import threading
import time
import venv
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import pytest

from visual_odom.bus.dds import configure_middleware, private_domain

# Before anything imports rclpy: this session's traffic stays on its own domain (held for the
# session, so another test run, an eval or a grade job on this host cannot pick it) and on this host.
os.environ["ROS_DOMAIN_ID"] = os.environ.get("VISUAL_ODOM_TEST_DOMAIN") or str(private_domain())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

configure_middleware()

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "fixtures"
KITTI_FIXTURE = FIXTURES / "kitti00_100f"
VIDEO_FIXTURE = FIXTURES / "kitti00_40f.mp4"
SHARED_DATA = REPO.parent / "shared" / "data"
"""The project's shared data (read-only, beside the repository; absent in a bare clone)."""


@pytest.fixture(scope="session", autouse=True)
def cpp_build_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One C++ build cache for the session (children inherit it): the HAL and rclcpp subset
    compile once, and nothing is written to the user's ``~/.cache``."""
    cache = tmp_path_factory.mktemp("cpp-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("VISUAL_ODOM_CACHE", str(cache))
        yield cache


@pytest.fixture(scope="session")
def kitti_dir() -> Path:
    return KITTI_FIXTURE


@pytest.fixture(scope="session")
def video_file() -> Path:
    return VIDEO_FIXTURE


def run_cli(*args: object, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``visual-odom ARGS`` as a user runs it, in a child process on this session's domain."""
    return subprocess.run(
        [sys.executable, "-m", "visual_odom.cli", *map(str, args)],
        check=False,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=os.environ.copy(),
    )


@pytest.fixture(scope="session")
def kitti_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 20-frame KITTI bag built from the fixture, once per session."""
    from visual_odom.bagtools import kitti_to_bag

    return kitti_to_bag(KITTI_FIXTURE, tmp_path_factory.mktemp("bags") / "kitti00_20f", frames=20)


@pytest.fixture
def ros_node():  # type: ignore[no-untyped-def]
    """A real rclpy node of the test's own, spun on a background thread."""
    import threading

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("test_probe", context=context)
    # Entities created while the executor waits join its wait set when it next wakes: a timer
    # wakes it, so a test's subscriptions made after this fixture start receiving at once.
    node.create_timer(0.05, lambda: None)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown(timeout_sec=2)
    node.destroy_node()  # type: ignore[no-untyped-call]
    rclpy.shutdown(context=context)


def start_cli(*args: object, domain: int | None = None) -> subprocess.Popen[str]:
    """``visual-odom ARGS`` in the background, on this session's domain or on ``domain``; stop it
    with ``stop_cli``."""
    env = os.environ.copy()
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    return subprocess.Popen(
        [sys.executable, "-m", "visual_odom.cli", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def stop_cli(process: subprocess.Popen[str]) -> tuple[int, str, str]:
    """SIGTERM, as a service manager would; the command must clean up and exit by itself."""
    process.terminate()
    out, err = process.communicate(timeout=30)
    return process.returncode, out, err


class Cli:
    """``visual-odom ARGS`` in a child process, as a user runs it, on this session's domain; two
    threads drain its stdout and stderr (a full pipe would block it) into ``output``, and
    ``wait_for`` reads the lines as they come."""

    URL = re.compile(r"visual-odom viewer: (http://\S+)")

    def __init__(self, *args: object, cwd: Path | None = None, domain: int | None = None) -> None:
        """``domain``: a ``ROS_DOMAIN_ID`` of its own (beside a runtime that holds the session's)."""
        env = os.environ.copy()
        if domain is not None:
            env["ROS_DOMAIN_ID"] = str(domain)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "visual_odom.cli", *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=cwd,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        for stream in (self.process.stdout, self.process.stderr):
            threading.Thread(target=self._drain, args=(stream,), daemon=True).start()

    def _drain(self, stream: IO[str]) -> None:
        for line in stream:
            self.output.append(line)
            self.lines.put(line)

    def wait_for(self, pattern: str | re.Pattern[str], timeout: float = 60.0) -> str:
        """What matches ``pattern`` in the first line from now on that has it; an AssertionError
        with the last lines of output after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(deadline - time.monotonic(), 0.01))
            except queue.Empty:
                last = "".join(self.output[-40:])
                raise AssertionError(f"no line matching {pattern!r} in {timeout:.0f} s:\n{last}") from None
            if match := re.search(pattern, line):
                return match.group(0)

    def url(self, timeout: float = 60.0) -> str:
        """The viewer's address, once the command prints it."""
        match = self.URL.search(self.wait_for(self.URL, timeout))
        assert match is not None
        return match.group(1)

    def stop(self) -> int:
        """SIGTERM, as a service manager would; SIGKILL if it has not exited 30 s later."""
        self.process.terminate()
        try:
            return self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


def free_port() -> int:
    """A TCP port nobody on this host listens on right now (for ``--port``)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until(predicate, timeout: float = 20.0) -> bool:  # type: ignore[no-untyped-def]
    """Poll a condition that no event announces (the ROS graph), up to ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return bool(predicate())


CHROMIUM = "/usr/bin/chromium"
"""Debian's browser; `make test` installs it. Never a downloaded one."""
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


@pytest.fixture(scope="module")
def browser():  # type: ignore[no-untyped-def]
    """Headless Debian chromium driven by playwright, one per test module."""
    from playwright.sync_api import sync_playwright

    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} is missing: run `make test` (it installs it) or `apt-get install chromium`")
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield launched
        launched.close()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """``browser`` on every test that drives chromium; ``slow`` on those and on the real CLI
    end to end (``pytest -m "not slow"`` is the fast part, a few seconds)."""
    for item in items:
        fixtures = getattr(item, "fixturenames", ())
        if "browser" in fixtures:
            item.add_marker(pytest.mark.browser)
            item.add_marker(pytest.mark.slow)
            # A software-rendered chromium on 2 shared cores misses a 10 s page wait now and then
            # (seen in full runs, never alone): such a test gets two more tries, its asserts unchanged.
            item.add_marker(pytest.mark.flaky(reruns=2))
        elif item.get_closest_marker("slow") is not None:
            # Real processes over real DDS on 2 cores: a discovery that matches late loses a
            # frame now and then (each full run showed one such test, a different one each time,
            # none failing alone or twice): one more try, its asserts unchanged.
            item.add_marker(pytest.mark.flaky(reruns=1))


def run_tool(*args: object, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """A program (not visual-odom) with its output kept, in ``cwd``."""
    return subprocess.run(
        [str(a) for a in args], cwd=cwd, check=False, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="session")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``bin/`` of a new venv with the project's wheel (not editable) installed, once per session.

    Building and installing the wheel is real; its dependencies (ROS 2 wheels, OpenCV, ...) are
    shared from the test's environment through a ``.pth`` file instead of being downloaded again."""
    root = tmp_path_factory.mktemp("package")
    built = run_tool(
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--no-deps",
        "--no-build-isolation",
        "-w",
        root / "dist",
        REPO,
        cwd=root,
    )
    assert built.returncode == 0, built.stderr
    (wheel,) = (root / "dist").glob("visual_odom-*.whl")
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=False)
    env_site = Path(sysconfig.get_path("purelib", vars={"base": env_dir, "platbase": env_dir}))
    shared = [p for p in site.getsitepackages() if Path(p, "rclpy").is_dir()]
    # The dependencies' own start-up hook (the ROS wheels' bootstrapper), then their folder.
    (env_site / "shared_dependencies.pth").write_text(
        "\n".join([*shared, "import ros_wheels_bootstrapper"]) + "\n"
    )
    python = env_dir / "bin" / "python"
    install = run_tool(python, "-m", "pip", "install", "--no-deps", "--no-index", wheel, cwd=root)
    if install.returncode != 0:  # a venv without pip: use ours to install into it
        install = run_tool(
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-index",
            "--target",
            env_site,
            wheel,
            cwd=root,
        )
    assert install.returncode == 0, install.stderr
    return env_dir / "bin"


SEGMENT_IN_MAPS = re.compile(r"/dev/shm/fastrtps_\S+")


class SharedMemoryWatch:
    """The Fast DDS segments that processes naming ``text`` map, sampled while they run (``seen``,
    and ``seen_by`` each command line); after they end, ``left_behind`` names those still there
    with nobody holding their lock. (Other sessions on this machine make and leave segments
    too: only ours are looked at.)"""

    def __init__(self, text: str) -> None:
        self.text, self.seen = text, set[str]()
        self.seen_by: dict[str, set[str]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def __enter__(self) -> SharedMemoryWatch:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _sample(self) -> None:
        while not self._stop.wait(0.1):
            for maps in Path("/proc").glob("[0-9]*/maps"):
                try:
                    command = (maps.parent / "cmdline").read_bytes().decode(errors="replace")
                    if self.text not in command:
                        continue
                    segments = set(SEGMENT_IN_MAPS.findall(maps.read_text()))
                except OSError:
                    continue
                self.seen.update(segments)
                self.seen_by.setdefault(command.replace("\0", " "), set()).update(segments)

    def left_behind(self) -> list[str]:
        stale = []
        for segment in self.seen:
            lock = Path(segment + "_el")
            try:
                fd = os.open(lock, os.O_RDWR)
            except OSError:
                continue  # removed: as it should be
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                stale.append(segment)
            except OSError:
                pass  # a live process holds it
            finally:
                os.close(fd)
        return stale
