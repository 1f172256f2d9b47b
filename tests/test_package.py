"""The package as a user installs it: a wheel in a new virtual environment (conftest's
``installed``), used from elsewhere."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from conftest import REPO, run_tool

pytestmark = pytest.mark.slow


def test_the_installed_package_is_not_the_checkout(installed: Path, tmp_path: Path) -> None:
    where = run_tool(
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
