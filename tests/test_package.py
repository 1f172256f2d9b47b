"""The package as a user installs it: a wheel in a new virtual environment, used from elsewhere.

Building and installing the wheel is real; its dependencies (ROS 2 wheels, OpenCV, ...) are
shared from the test's environment through a ``.pth`` file instead of being downloaded again.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from conftest import REPO

pytestmark = pytest.mark.slow


def _run(*args: object, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(a) for a in args], cwd=cwd, check=False, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``bin/`` of a new venv with the project's wheel (not editable) installed."""
    root = tmp_path_factory.mktemp("package")
    built = _run(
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
    install = _run(python, "-m", "pip", "install", "--no-deps", "--no-index", wheel, cwd=root)
    if install.returncode != 0:  # a venv without pip: use ours to install into it
        install = _run(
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


def test_the_installed_package_is_not_the_checkout(installed: Path, tmp_path: Path) -> None:
    where = _run(
        installed / "python", "-c", "import visual_odom, WebGUI; print(visual_odom.__file__)", cwd=tmp_path
    )
    assert where.returncode == 0, where.stderr
    assert str(REPO) not in where.stdout and "site-packages" in where.stdout, where.stdout


def test_demo_and_eval_run_from_another_folder(installed: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PATH": f"{installed}{os.pathsep}{os.environ['PATH']}"}
    demo = subprocess.run(
        ["visual-odom", "demo", "--no-gui"],
        cwd=tmp_path,
        env=env,
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert demo.returncode == 0, demo.stderr
    assert (
        "ate_sim3_rmse_m" in demo.stdout and (tmp_path / "build" / "demo" / "out" / "metrics.json").is_file()
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    evaluated = subprocess.run(
        ["visual-odom", "eval", tmp_path / "build" / "demo" / "kitti00_100f", "--frames", "20"],
        cwd=elsewhere,
        env=env,
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert evaluated.returncode == 0, evaluated.stderr
    assert "frames_estimated" in evaluated.stdout and "reference.py" in evaluated.stdout
