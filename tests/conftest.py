"""Test session set-up: its own ROS_DOMAIN_ID, loopback only, the project's middleware profile."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Before anything imports rclpy: this session's traffic stays on its own domain and on this host.
os.environ["ROS_DOMAIN_ID"] = os.environ.get("VISUAL_ODOM_TEST_DOMAIN", str(1 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from visual_odom.dds import configure_middleware  # noqa: E402

configure_middleware()

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "fixtures"
KITTI_FIXTURE = FIXTURES / "kitti00_100f"
VIDEO_FIXTURE = FIXTURES / "kitti00_40f.mp4"


@pytest.fixture(scope="session")
def kitti_dir() -> Path:
    return KITTI_FIXTURE


@pytest.fixture(scope="session")
def video_file() -> Path:
    return VIDEO_FIXTURE
