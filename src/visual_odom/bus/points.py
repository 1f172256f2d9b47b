"""3D points <-> sensor_msgs/PointCloud2, in one place for the HAL, nodes and the viewer.

A cloud is N×3 positions (float32 on the wire, metres, in the frame of the header; for the
exercise camera 0's optical frame at frame 0) with optional N×3 RGB colours (uint8), packed
into one float32 ``rgb`` field the way PCL and RViz read it (``0x00RRGGBB``).

The HAL and the viewer use raw CDR (``encode_cloud``/``decode_cloud``, by ``_cdr``): rclpy's
message path took ~1.5 ms for 250 points, a tenth of a lockstep frame. ``cloud_message`` gives
an rclpy message for a ROS 2-direct node.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from ._cdr import CdrReader, CdrWriter

_XYZ = ("x", "y", "z")
_FIELD_BYTES_MIN = 14
"""The CDR of a PointField takes at least its name's length and NUL (5 bytes), offset (4),
datatype (1) and count (4), padding aside: a count of fields that cannot fit is refused before
the loop."""


class FieldMessage(NamedTuple):
    """A ``sensor_msgs/PointField`` without its ``count`` (``cloud_points`` reads one value a field)."""

    name: str
    offset: int
    datatype: int


class CloudMessage(NamedTuple):
    """The fields of a ``sensor_msgs/PointCloud2`` that ``cloud_points`` reads, from raw CDR
    (``data``: a view of the message's immutable bytes)."""

    height: int
    width: int
    fields: list[FieldMessage]
    is_bigendian: int
    point_step: int
    data: np.ndarray


def as_points(points: object, colors: object = None) -> tuple[np.ndarray, np.ndarray | None]:
    """N×3 finite float32 positions and N×3 uint8 colours (or None), or a clear ValueError."""
    xyz = np.asarray(points, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"showPoints takes an N×3 array of points, got shape {xyz.shape}")
    if not np.all(np.isfinite(xyz)):
        raise ValueError("showPoints got a non-finite coordinate; drop the points at infinity first")
    if colors is None:
        return xyz.astype(np.float32), None
    rgb = np.asarray(colors)
    if rgb.ndim == 1 and rgb.shape == (3,):
        rgb = np.broadcast_to(rgb, xyz.shape)
    integers = np.issubdtype(rgb.dtype, np.integer)
    if rgb.shape != xyz.shape or not integers or rgb.min(initial=0) < 0 or rgb.max(initial=0) > 255:
        raise ValueError(
            f"showPoints colors must be N×3 (or one) RGB of 0-255 integers, got {rgb.dtype} {rgb.shape}"
        )
    return xyz.astype(np.float32), rgb.astype(np.uint8)


def _layout(points: np.ndarray, colors: np.ndarray | None) -> tuple[list[str], np.ndarray]:
    """Field names and the N×(3|4) float32 rows of a cloud (rgb packed into the 4th)."""
    if colors is None:
        return list(_XYZ), np.ascontiguousarray(points, dtype=np.float32)
    rows = np.empty((len(points), 4), np.float32)
    rows[:, :3] = points
    rgb = colors.astype(np.uint32)
    rows[:, 3] = ((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).view(np.float32)
    return [*_XYZ, "rgb"], rows


def cloud_message(points: np.ndarray, colors: np.ndarray | None = None) -> PointCloud2:
    """An rclpy PointCloud2 (header left to the caller) of N×3 ``points``, N×3 uint8 ``colors``."""
    names, rows = _layout(points, colors)
    fields = [
        PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate(names)
    ]
    msg = PointCloud2(height=1, width=len(rows), fields=fields, is_bigendian=False, is_dense=True)
    msg.point_step = 4 * len(names)
    msg.row_step = msg.point_step * len(rows)
    msg.data = rows.tobytes()
    return msg


def encode_cloud(points: np.ndarray, colors: np.ndarray | None, stamp_ns: int, frame_id: str) -> bytes:
    """Raw CDR ``sensor_msgs/msg/PointCloud2`` of N×3 ``points`` and N×3 uint8 ``colors``."""
    names, rows = _layout(points, colors)
    cloud = CdrWriter()
    cloud.header(stamp_ns, frame_id)
    cloud.uint32(1)  # height
    cloud.uint32(len(rows))  # width
    cloud.uint32(len(names))
    for i, name in enumerate(names):
        cloud.string(name)
        cloud.uint32(4 * i)  # offset
        cloud.uint8(PointField.FLOAT32)
        cloud.uint32(1)  # count
    cloud.uint8(0)  # is_bigendian
    cloud.uint32(4 * len(names))  # point_step
    cloud.uint32(4 * len(names) * len(rows))  # row_step
    cloud.octets(rows.reshape(-1).data.cast("B"))
    cloud.uint8(1)  # is_dense
    return cloud.getvalue()


def read_cloud(raw: bytes) -> CloudMessage:
    """The fields of a raw CDR PointCloud2 (its points not copied); ValueError when it is not one."""
    try:
        reader = CdrReader(raw)
        reader.header()
        height, width = reader.uint32(), reader.uint32()
        fields = []
        count = reader.uint32()
        if count * _FIELD_BYTES_MIN > len(raw):
            raise ValueError(f"{count} fields cannot fit in its {len(raw)} bytes")
        for _ in range(count):
            fields.append(FieldMessage(reader.string(), reader.uint32(), reader.uint8()))
            reader.uint32()  # count
        is_bigendian, point_step = reader.uint8(), reader.uint32()
        reader.uint32()  # row_step
        return CloudMessage(height, width, fields, is_bigendian, point_step, reader.octets())
    except ValueError as err:
        raise ValueError(f"not a CDR PointCloud2 ({err})") from err


def decode_cloud(raw: bytes) -> tuple[np.ndarray, np.ndarray | None]:
    """``cloud_points`` of a raw CDR PointCloud2; ValueError when it is not one."""
    return cloud_points(read_cloud(raw))


def cloud_points(msg: object) -> tuple[np.ndarray, np.ndarray | None]:
    """N×3 float32 positions and N×3 uint8 colours (None without an ``rgb``/``rgba`` field) of a
    PointCloud2 with float32 ``x``, ``y``, ``z`` fields, any point step; ValueError otherwise."""
    fields = {f.name: f for f in msg.fields}  # type: ignore[attr-defined]
    if not all(name in fields and fields[name].datatype == PointField.FLOAT32 for name in _XYZ):
        raise ValueError("the PointCloud2 has no float32 x, y, z fields")
    if msg.is_bigendian:  # type: ignore[attr-defined]
        raise ValueError("big-endian PointCloud2 is not supported")
    count = int(msg.width) * int(msg.height)  # type: ignore[attr-defined]
    step = int(msg.point_step)  # type: ignore[attr-defined]
    raw = np.asarray(msg.data, np.uint8).reshape(-1)  # type: ignore[attr-defined]
    if count == 0:
        return np.empty((0, 3), np.float32), None
    if step <= 0 or len(raw) < count * step:
        raise ValueError(f"the PointCloud2 holds {len(raw)} bytes, not {count} points of {step}")
    rows = raw[: count * step].reshape(count, step)

    def column(name: str) -> np.ndarray:
        offset = int(fields[name].offset)
        return rows[:, offset : offset + 4].copy().view(np.float32).ravel()

    xyz = np.column_stack([column(name) for name in _XYZ])
    color_field = next((name for name in ("rgb", "rgba") if name in fields), None)
    if color_field is None:
        return xyz, None
    packed = column(color_field).view(np.uint32)
    rgb = np.column_stack([(packed >> 16) & 0xFF, (packed >> 8) & 0xFF, packed & 0xFF]).astype(np.uint8)
    return xyz, rgb
