"""3D points <-> sensor_msgs/PointCloud2 (bus/points.py), checked on real rclpy messages."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from visual_odom.bagtools._typestore import TYPESTORE, header
from visual_odom.bus.points import as_points, cloud_message, cloud_points, decode_cloud, encode_cloud


def test_points_and_colours_survive_a_serialized_round_trip() -> None:
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(500, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (500, 3)).astype(np.uint8)
    for colors in (None, rgb):
        msg = deserialize_message(serialize_message(cloud_message(xyz, colors)), PointCloud2)
        assert (msg.width, msg.height, msg.point_step) == (500, 1, 12 if colors is None else 16)
        back, back_rgb = cloud_points(msg)
        np.testing.assert_array_equal(back, xyz)
        if colors is None:
            assert back_rgb is None
        else:
            np.testing.assert_array_equal(back_rgb, rgb)
    assert cloud_points(cloud_message(np.empty((0, 3), np.float32)))[0].shape == (0, 3)


def test_the_raw_cdr_of_the_hal_is_the_message_rclpy_reads() -> None:
    xyz = np.array([[1.0, 2.0, 3.0], [-4.0, 5.5, 60.0]], np.float32)
    rgb = np.array([[255, 0, 10], [1, 2, 3]], np.uint8)
    raw = encode_cloud(xyz, rgb, 1_700_000_000_123_456_789, "world")
    msg = deserialize_message(raw, PointCloud2)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (
        1_700_000_000,
        123_456_789,
        "world",
    )
    back, back_rgb = cloud_points(msg)
    np.testing.assert_array_equal(back, xyz)
    assert back_rgb is not None and back_rgb.tolist() == rgb.tolist()
    np.testing.assert_array_equal(decode_cloud(serialize_message(cloud_message(xyz)))[0], xyz)


@pytest.mark.parametrize("frame_id", ["", "w", "wo", "wor", "world"])
@pytest.mark.parametrize("with_colors", [False, True])
def test_the_raw_cdr_is_byte_for_byte_rosbags_own(frame_id: str, with_colors: bool) -> None:
    """Against rosbags' serializer of the same message, for frame ids of every CDR padding."""
    xyz = np.array([[1.0, 2.0, 3.0], [-4.0, 5.5, 60.0]], np.float32)
    rgb = np.array([[255, 0, 10], [1, 2, 3]], np.uint8) if with_colors else None
    names = ["x", "y", "z", "rgb"] if with_colors else ["x", "y", "z"]
    rows = np.array(cloud_message(xyz, rgb).data, np.uint8)
    field_type = TYPESTORE.types["sensor_msgs/msg/PointField"]
    msg = TYPESTORE.types["sensor_msgs/msg/PointCloud2"](
        header=header(1_700_000_000_123_456_789, frame_id),
        height=1,
        width=2,
        fields=[field_type(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(names)],
        is_bigendian=False,
        point_step=4 * len(names),
        row_step=8 * len(names),
        data=rows,
        is_dense=True,
    )
    raw = encode_cloud(xyz, rgb, 1_700_000_000_123_456_789, frame_id)
    assert raw == bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
    back, back_rgb = decode_cloud(raw)
    np.testing.assert_array_equal(back, xyz)
    assert (back_rgb is None) if rgb is None else back_rgb.tolist() == rgb.tolist()


def test_bytes_that_are_not_a_cloud_are_a_clear_error() -> None:
    raw = encode_cloud(np.zeros((4, 3), np.float32), None, 1, "world")
    for cut in (raw[:3], raw[:20], raw[:-10]):
        with pytest.raises(ValueError, match="not a CDR PointCloud2"):
            decode_cloud(cut)
    claims = bytearray(raw)  # header (stamp 8, "world" 4 + 6 + 2 of padding), height, width: 32
    claims[4 + 28 : 4 + 32] = (2**32 - 1).to_bytes(4, "little")  # the number of fields
    with pytest.raises(ValueError, match="4294967295 fields cannot fit"):
        decode_cloud(bytes(claims))


def test_a_cloud_with_padding_and_other_fields_is_read_by_field_offsets() -> None:
    """As PCL writes them: x, y, z, a pad, intensity, rgb at offset 16, 32 bytes a point."""
    count = 4
    rows = np.zeros((count, 32), np.uint8)
    xyz = np.arange(count * 3, dtype=np.float32).reshape(count, 3)
    rows[:, 0:12] = xyz.view(np.uint8).reshape(count, 12)
    rows[:, 16:20] = np.full(count, 0x00FF8001, np.uint32).view(np.uint8).reshape(count, 4)
    fields = [
        PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate("xyz")
    ]
    fields += [
        PointField(name="rgb", offset=16, datatype=PointField.FLOAT32, count=1),
        PointField(name="intensity", offset=20, datatype=PointField.FLOAT32, count=1),
    ]
    msg = PointCloud2(height=1, width=count, fields=fields, point_step=32, row_step=32 * count)
    msg.data = rows.tobytes()
    back, rgb = cloud_points(msg)
    np.testing.assert_array_equal(back, xyz)
    assert rgb is not None and rgb.tolist() == [[255, 128, 1]] * count


@pytest.mark.parametrize(
    ("points", "colors", "message"),
    [
        (np.zeros((5, 2)), None, "N×3"),
        ([[0.0, 0.0, np.inf]], None, "non-finite"),
        (np.zeros((5, 3)), np.zeros((4, 3), np.uint8), "colors"),
        (np.zeros((5, 3)), np.full((5, 3), 0.5), "colors"),
        (np.zeros((5, 3)), np.full((5, 3), 300), "colors"),
    ],
    ids=["not-3d", "infinite", "colour-count", "float-colours", "colour-range"],
)
def test_bad_points_are_refused_with_what_to_do(points: object, colors: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        as_points(points, colors)


def test_one_colour_is_given_to_every_point_and_a_cloud_without_xyz_is_refused() -> None:
    _, rgb = as_points(np.zeros((3, 3)), (10, 20, 30))
    assert rgb is not None and rgb.tolist() == [[10, 20, 30]] * 3
    msg = cloud_message(np.zeros((3, 3), np.float32))
    msg.fields = msg.fields[:2]
    with pytest.raises(ValueError, match="x, y, z"):
        cloud_points(msg)
