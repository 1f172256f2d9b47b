"""The viewer's 3D points layer (viewer/_points.py) on a real viser server."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import viser
from rclpy.serialization import serialize_message

from visual_odom.bus.points import cloud_message, encode_cloud
from visual_odom.viewer._points import CHUNK_POINTS, MAX_POINTS, POINTS_COLOR, PointsLayer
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
    np.testing.assert_allclose(layer.drawn_points(), optical_to_display(first))  # forward is display +x
    assert layer.drawn_colors().tolist() == [list(POINTS_COLOR)]
    for k in range(5):  # 5 × 5,000: the oldest points go, the first one first
        cloud = np.full((5_000, 3), k + 2, np.float32)
        layer.offer(encode_cloud(cloud, np.full((5_000, 3), 7, np.uint8), 0, "world"))
        if k == 1:
            layer.refresh(0, IDENTITY)  # drawn in two goes: the open chunk grows across them
    layer.refresh(0, IDENTITY)
    drawn = layer.drawn_points()
    assert layer.count == MAX_POINTS == len(drawn)
    assert not np.any(np.all(drawn == optical_to_display(first), axis=1))
    np.testing.assert_allclose(drawn[-1], optical_to_display(np.full((1, 3), 6.0))[0])  # the newest kept
    chunks = [len(c.points) for c in layer._chunks]
    assert max(chunks) <= CHUNK_POINTS and sum(chunks) == MAX_POINTS  # drawn in chunks, not whole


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
    frame = layer._frame  # the chunks' parent carries the transform
    assert frame is not None and layer.visible
    np.testing.assert_allclose(np.broadcast_to(frame.scale, 3), 2.0)
    np.testing.assert_allclose(frame.position, aligned[2])
    layer.refresh(1, aligned)  # the estimate restarted
    assert layer.count == 0 and not layer.visible


def test_a_cloud_without_xyz_is_skipped_not_raised(server: viser.ViserServer) -> None:
    layer = PointsLayer(server)
    msg = cloud_message(np.zeros((3, 3), np.float32))
    msg.fields = msg.fields[:1]
    layer.offer(serialize_message(msg))
    layer.offer(b"not a message")
    assert layer.count == 0
