"""The viewer's 3D points layer (viewer/_points.py) on a real viser server."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import viser
from rclpy.serialization import serialize_message

from visual_odom.bus.points import cloud_message, encode_cloud
from visual_odom.viewer._points import MAX_POINTS, POINTS_COLOR, PointsLayer
from visual_odom.viewer._world import optical_to_display

IDENTITY = (1.0, np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


def test_the_newest_points_are_drawn_in_the_display_frame_and_the_oldest_drop(
    server: viser.ViserServer,
) -> None:
    layer = PointsLayer(server)
    layer.refresh(0, IDENTITY)
    assert not layer.visible  # nothing yet
    first = np.array([[1.0, 2.0, 10.0]], np.float32)
    layer.offer(encode_cloud(first, None, 0, "world"))
    layer.refresh(0, IDENTITY)
    assert layer.visible and layer.count == 1
    handle = layer._handle
    assert handle is not None
    np.testing.assert_allclose(handle.points, optical_to_display(first))  # forward is display +x
    assert handle.colors.tolist() == [list(POINTS_COLOR)]
    for _ in range(5):  # 5 × 5,000: the oldest clouds go, the first one first
        layer.offer(
            encode_cloud(np.ones((5_000, 3), np.float32), np.full((5_000, 3), 7, np.uint8), 0, "world")
        )
    layer.refresh(0, IDENTITY)
    assert layer.count == MAX_POINTS == len(handle.points)
    assert not np.any(np.all(handle.points == optical_to_display(first), axis=1))


def test_the_checkbox_hides_them_the_alignment_moves_them_and_a_new_run_clears_them(
    server: viser.ViserServer,
) -> None:
    layer = PointsLayer(server)
    layer.offer(serialize_message(cloud_message(np.zeros((10, 3), np.float32))))  # as a node sends it
    layer.refresh(0, IDENTITY)
    layer.checkbox.value = False  # type: ignore[misc]  # viser's setter takes T | ndarray, mypy reads no setter
    layer.refresh(0, IDENTITY)
    assert not layer.visible and layer.count == 10
    layer.checkbox.value = True  # type: ignore[misc]
    aligned = (2.0, np.array([0.0, 0.0, 0.0, 1.0]), np.array([1.0, 2.0, 3.0]))
    layer.refresh(0, aligned)
    handle = layer._handle
    assert handle is not None and layer.visible
    np.testing.assert_allclose(np.broadcast_to(handle.scale, 3), 2.0)
    np.testing.assert_allclose(handle.position, aligned[2])
    layer.refresh(1, aligned)  # the estimate restarted
    assert layer.count == 0 and not layer.visible


def test_a_cloud_without_xyz_is_skipped_not_raised(server: viser.ViserServer) -> None:
    layer = PointsLayer(server)
    msg = cloud_message(np.zeros((3, 3), np.float32))
    msg.fields = msg.fields[:1]
    layer.offer(serialize_message(msg))
    layer.offer(b"not a message")
    assert layer.count == 0
