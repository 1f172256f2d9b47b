"""Compile a student's C++ file against the HAL / rclcpp subset, with a content-keyed build cache.

The ROS 2 side comes from the ros-jazzy wheels in this interpreter's environment: headers under
``<prefix>/include/<pkg>/``, libraries under ``<prefix>/lib`` and the wheels' vendored libraries in
``site-packages/ros_*.libs``. Those libraries find each other only through ``LD_LIBRARY_PATH``
(which the wheels' bootstrapper sets for Python), so a binary gets them as RPATH: a DT_RPATH
(``--disable-new-dtags``), because a DT_RUNPATH would not apply to their own dependencies.
``-rpath-link`` lets the linker check every one of those dependencies instead of allowing
undefined symbols. librcl pulls in the wheels' ``rosidl_generator_py`` libraries, which refer to
libpython, so libpython is linked too (never initialised: no interpreter runs).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import shlex
import shutil
import subprocess
import sysconfig
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from ..errors import StudentCodeError

PACKAGE_DIR = Path(__file__).parent
INCLUDE_DIR = PACKAGE_DIR / "include"
SUPPORT_DIR = PACKAGE_DIR / "support"
RUNNERS_DIR = PACKAGE_DIR / "runners"

CXX_SUFFIXES = (".cpp", ".cc", ".cxx")
CXXFLAGS = ("-std=c++17", "-O2", "-pthread", "-fdiagnostics-color=never")
KEPT_BUILDS = 50
"""Student builds kept in the cache (the newest); each is a binary of about 0.3 MB."""
KEPT_SUPPORT = 5
"""Versions of the HAL and rclcpp subset kept (0.8 MB each)."""

_MAIN = re.compile(r"^\s*(?:int|auto)\s+main\s*\(", re.MULTILINE)
_USER_NODE = re.compile(r"\bclass\s+UserNode\b")
_EXERCISE = re.compile(r"\bvoid\s+exercise\s*\(\s*(?:void)?\s*\)")


def is_cpp(path: Path) -> bool:
    return path.suffix.lower() in CXX_SUFFIXES


@dataclass(frozen=True)
class Build:
    executable: Path
    seconds: float
    """Compile and link time (0 when the cache had it)."""
    cached: bool
    kind: str
    """``hal`` (defines ``void exercise()``), ``node`` (``class UserNode``) or ``main`` (its own)."""


@dataclass(frozen=True)
class Toolchain:
    compiler: str
    compile_flags: tuple[str, ...]
    link_flags: tuple[str, ...]
    identity: str
    """What a build depends on besides the sources: compiler version, flags, paths."""


def cache_dir() -> Path:
    """``$VISUAL_ODOM_CACHE``, else ``$XDG_CACHE_HOME/visual_odom/cpp`` (``~/.cache/...``)."""
    if os.environ.get("VISUAL_ODOM_CACHE"):
        return Path(os.environ["VISUAL_ODOM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "visual_odom" / "cpp"


@cache
def toolchain() -> Toolchain:
    """g++, OpenCV (pkg-config) and the ROS 2 wheels of this environment; else one clear error."""
    compiler = os.environ.get("CXX", "g++")
    if shutil.which(compiler) is None:
        raise StudentCodeError(
            f"no C++ compiler ({compiler}): install g++ (apt-get install g++) to run .cpp files"
        )
    try:
        opencv = subprocess.run(
            ["pkg-config", "--cflags", "--libs", "opencv4"], capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError) as err:
        raise StudentCodeError(
            "OpenCV for C++ not found (pkg-config opencv4): install libopencv-dev and pkg-config"
        ) from err
    site, prefix = _ros_environment()
    ros_lib = prefix / "lib"
    vendored = sorted(str(p) for p in site.glob("ros_*.libs") if p.is_dir())
    libpython = _libpython()
    library_path = ":".join([str(ros_lib), str(libpython.parent), *vendored])
    ros_includes = sorted(
        p for p in (prefix / "include").iterdir() if p.is_dir() and not p.name.startswith("python")
    )
    typesupport = sorted(p.name[3:-3] for p in ros_lib.glob("lib*__rosidl_typesupport_cpp.so"))
    compile_flags = (
        *CXXFLAGS,
        f"-I{INCLUDE_DIR}",
        *(f for d in ros_includes for f in ("-isystem", str(d))),
        *(f for f in opencv if not f.startswith("-l") and not f.startswith("-L")),
    )
    link_flags = (
        f"-L{ros_lib}",
        "-Wl,--disable-new-dtags",
        f"-Wl,-rpath,{library_path}",
        f"-Wl,-rpath-link,{library_path}",
        "-Wl,--as-needed",
        *(f for f in opencv if f.startswith("-l") or f.startswith("-L")),
        "-lrcl",
        "-lrmw",
        "-lrcutils",
        "-lrosidl_runtime_c",
        "-lrosidl_typesupport_cpp",
        *(f"-l{name}" for name in typesupport),
        "-Wl,--no-as-needed",
        str(libpython),
    )
    version = subprocess.run([compiler, "--version"], check=False, capture_output=True, text=True).stdout
    identity = json.dumps([version, compile_flags, link_flags])
    return Toolchain(compiler, compile_flags, link_flags, identity)


def _ros_environment() -> tuple[Path, Path]:
    """The site-packages holding the ros-jazzy wheels (found through rclpy, so a venv that shares
    them through a .pth works too) and their prefix, whose lib/ and include/ the wheels fill."""
    spec = importlib.util.find_spec("rclpy")
    if spec is None or spec.origin is None:
        raise StudentCodeError("rclpy is not installed: install visual-odom with its ros-jazzy wheels")
    site = Path(spec.origin).resolve().parent.parent
    prefix = site.parents[2]  # <prefix>/lib/pythonX.Y/site-packages
    if not (prefix / "lib" / "librcl.so").is_file():
        raise StudentCodeError(
            f"no librcl.so in {prefix / 'lib'}: install visual-odom with its ros-jazzy wheels"
        )
    return site, prefix


def _libpython() -> Path:
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("LDLIBRARY")
    if not (sysconfig.get_config_var("Py_ENABLE_SHARED") and libdir and name):
        raise StudentCodeError(
            "this Python has no shared libpython, which the ROS 2 wheels' librcl needs for C++: "
            "use a Python built with --enable-shared "
            "(Debian's, or pyenv with PYTHON_CONFIGURE_OPTS=--enable-shared)"
        )
    path = Path(str(libdir)) / str(name)
    if not path.exists():
        raise StudentCodeError(f"{path} is missing: reinstall Python with its shared library")
    return path


def _digest(parts: Iterable[bytes]) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()[:24]


def _project_sources() -> list[Path]:
    return sorted(p for d in (INCLUDE_DIR, SUPPORT_DIR, RUNNERS_DIR) for p in d.rglob("*") if p.is_file())


def _run_compiler(args: list[str], on_line: Callable[[str], None]) -> bool:
    """Run the compiler, passing its output on line by line (as it prints it); True on success."""
    process = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace"
    )
    assert process.stdout is not None
    for line in process.stdout:
        on_line(line.rstrip("\n"))
    return process.wait() == 0


def support_library(tools: Toolchain, on_line: Callable[[str], None]) -> Path:
    """The HAL and the rclcpp subset, compiled once per content of their sources (cached)."""
    key = _digest([tools.identity.encode(), *(p.read_bytes() + str(p).encode() for p in _project_sources())])
    library = cache_dir() / f"support-{key}" / "libvisual_odom_cpp.a"
    if library.is_file():
        os.utime(library.parent)  # in use: kept by _prune
        return library
    on_line("visual-odom: building the C++ HAL and rclcpp subset (once per version)")
    with tempfile.TemporaryDirectory(dir=_ensure(cache_dir())) as tmp:
        objects = []
        processes = []
        for source in sorted(SUPPORT_DIR.glob("*.cpp")):
            obj = Path(tmp) / f"{source.stem}.o"
            objects.append(str(obj))
            args = [tools.compiler, *tools.compile_flags, "-c", str(source), "-o", str(obj)]
            processes.append(
                subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            )
        failed = False
        for process in processes:
            output, _ = process.communicate()
            for line in output.splitlines():
                on_line(line)
            failed = failed or process.returncode != 0
        if failed:
            raise StudentCodeError(
                "visual_odom's C++ support library does not compile (output above): a bug to report"
            )
        archive = Path(tmp) / library.name
        subprocess.run(["ar", "rcs", str(archive), *objects], check=True)
        _publish(Path(tmp), library.parent, [archive])
    return library


def student_kind(source: str) -> str:
    if _MAIN.search(source):
        return "main"
    if _USER_NODE.search(source):
        return "node"
    if _EXERCISE.search(source):
        return "hal"
    raise StudentCodeError(
        'a C++ exercise defines `void exercise()` (HAL: #include "WebGUI.hpp"), '
        "`class UserNode : public rclcpp::Node` (ROS 2-direct) or its own main()"
    )


def build_student(path: Path, on_line: Callable[[str], None] = print) -> Build:
    """The student's executable: from the cache when the file, what it includes from its own
    folder and the project's headers are unchanged; else compiled now. Compiler output goes to
    ``on_line`` as the compiler prints it (file:line:col); a failed build raises StudentCodeError."""
    path = path.resolve()
    started = time.monotonic()
    tools = toolchain()
    library = support_library(tools, on_line)
    source = path.read_text(errors="replace")
    kind = student_kind(source)
    key = _digest([path.read_bytes(), str(path).encode(), kind.encode(), library.parent.name.encode()])
    entry = cache_dir() / f"{path.stem}-{key}"
    executable = entry / path.stem
    if executable.is_file() and _deps_unchanged(entry / "deps.json"):
        os.utime(entry)  # the newest builds are the ones kept
        return Build(executable, 0.0, True, kind)
    on_line(f"visual-odom: compiling {path.name} (C++17, -O2) …")
    with tempfile.TemporaryDirectory(dir=_ensure(cache_dir())) as tmp:
        out = Path(tmp) / path.stem
        depfile = Path(tmp) / "student.d"
        if kind == "main":
            sources = [str(path)]
        else:
            runner = RUNNERS_DIR / ("hal_main.cpp" if kind == "hal" else "node_main.cpp")
            sources = [f"-DVISUAL_ODOM_STUDENT_FILE={_c_string(str(path))}", str(runner)]
        args = [
            tools.compiler,
            *tools.compile_flags,
            f"-I{path.parent}",
            "-MMD",
            "-MF",
            str(depfile),
            *sources,
            "-o",
            str(out),
            str(library),
            *tools.link_flags,
        ]
        if not _run_compiler(args, on_line):
            raise StudentCodeError(
                f"{path.name} does not compile (compiler output above); fix it and run again"
            )
        deps = Path(tmp) / "deps.json"
        deps.write_text(json.dumps(_dependencies(depfile, exclude={path, *_project_sources()})))
        _publish(Path(tmp), entry, [out, deps])
    _prune(cache_dir())
    seconds = time.monotonic() - started
    on_line(f"visual-odom: compiled {path.name} in {seconds:.1f} s")
    return Build(executable, seconds, False, kind)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _dependencies(depfile: Path, exclude: set[Path]) -> dict[str, str]:
    """The student's own headers (from -MMD: not system ones) with their content hashes."""
    text = depfile.read_text().replace("\\\n", " ")
    _, _, listed = text.partition(":")
    found = {}
    for name in shlex.split(listed):
        dep = Path(name).resolve()
        if dep.is_file() and dep not in exclude and not dep.is_relative_to(PACKAGE_DIR):
            found[str(dep)] = _digest([dep.read_bytes()])
    return found


def _deps_unchanged(deps_file: Path) -> bool:
    try:
        deps = json.loads(deps_file.read_text())
        return all(Path(p).is_file() and _digest([Path(p).read_bytes()]) == h for p, h in deps.items())
    except (OSError, ValueError):
        return False


def _ensure(directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    return directory


def _publish(tmp: Path, entry: Path, files: list[Path]) -> None:
    """Move a finished build into the cache in one rename (a concurrent twin may win: fine)."""
    staging = Path(tempfile.mkdtemp(dir=tmp.parent, prefix=".staging-"))
    for f in files:
        os.replace(f, staging / f.name)
    try:
        os.rename(staging, entry)
    except OSError:  # the same build got there first, or an older one of a changed header
        shutil.rmtree(entry, ignore_errors=True)
        try:
            os.rename(staging, entry)
        except OSError:
            shutil.rmtree(staging, ignore_errors=True)


def _prune(root: Path) -> None:
    """Keep the newest builds: KEPT_BUILDS students, KEPT_SUPPORT libraries."""
    entries = [p for p in root.iterdir() if p.is_dir() and not p.name.startswith((".", "tmp"))]
    for prefix_is_support, kept in ((False, KEPT_BUILDS), (True, KEPT_SUPPORT)):
        group = [p for p in entries if p.name.startswith("support-") == prefix_is_support]
        group.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for old in group[kept:]:
            shutil.rmtree(old, ignore_errors=True)
