"""The C++ exercises from an installed wheel: its headers and sources ship as package data."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def test_the_installed_wheel_compiles_and_evaluates_its_cpp_reference(
    installed: Path, kitti_bag: Path, tmp_path: Path
) -> None:
    env = {
        **os.environ,
        "PATH": f"{installed}{os.pathsep}{os.environ['PATH']}",
        "VISUAL_ODOM_CACHE": str(tmp_path / "cache"),
    }
    where = subprocess.run(
        [installed / "python", "-c", "from visual_odom.bundled import EXERCISES; print(EXERCISES)"],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    reference = Path(where.stdout.strip()) / "reference.cpp"
    assert "site-packages" in str(reference) and reference.is_file()
    evaluated = subprocess.run(
        ["visual-odom", "eval", kitti_bag, "--solution", reference],
        cwd=tmp_path,
        env=env,
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert evaluated.returncode == 0, evaluated.stdout + evaluated.stderr
    assert "compiled reference.cpp" in evaluated.stdout and "frames_estimated        20" in evaluated.stdout
