"""Image messages as raw CDR bytes <-> numpy arrays.

Frames are 1.4 MB: rclpy's message classes copy ``data`` element by element, so every image
crosses the bus serialized (rclpy's raw publish/subscribe) and is (de)serialized here with
rosbags' CDR code, which maps ``data`` straight onto a numpy array.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from rosbags.typesys import Stores, get_typestore

from ..errors import ImageEncodingError
from ..types import ns_to_stamp, stamp_to_ns

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""rosbags' message definitions; Humble's sensor/geometry messages are identical."""

_Image = TYPESTORE.types["sensor_msgs/msg/Image"]
_Header = TYPESTORE.types["std_msgs/msg/Header"]
_Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
IMAGE_TYPE = "sensor_msgs/msg/Image"
_NO_PIXELS = np.zeros(0, np.uint8)

# encoding -> (channels, dtype, conversion to BGR or None)
_ENCODINGS: dict[str, tuple[int, type, int | None]] = {
    "mono8": (1, np.uint8, cv2.COLOR_GRAY2BGR),
    "8UC1": (1, np.uint8, cv2.COLOR_GRAY2BGR),
    "mono16": (1, np.uint16, cv2.COLOR_GRAY2BGR),
    "16UC1": (1, np.uint16, cv2.COLOR_GRAY2BGR),
    "bgr8": (3, np.uint8, None),
    "8UC3": (3, np.uint8, None),
    "rgb8": (3, np.uint8, cv2.COLOR_RGB2BGR),
    "bgra8": (4, np.uint8, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, np.uint8, cv2.COLOR_RGBA2BGR),
}
SUPPORTED_ENCODINGS = tuple(_ENCODINGS)


def image_to_bgr(msg: Any, *, writable: bool = True) -> np.ndarray:
    """Decode a rosbags ``sensor_msgs/msg/Image`` into a new H×W×3 uint8 BGR array.

    Accepts any row ``step`` (padding is dropped) and either byte order for 16-bit images,
    which are scaled to 8 bit for display and tracking. ``writable=False``: a bgr8 image may come
    back as a read-only view of the message's bytes (no copy), for readers that only look.
    """
    encoding = msg.encoding
    if encoding not in _ENCODINGS:
        raise ImageEncodingError(
            f"image encoding {encoding!r} is not supported; publish one of {', '.join(SUPPORTED_ENCODINGS)}"
        )
    channels, dtype, conversion = _ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    itemsize = np.dtype(dtype).itemsize
    row_bytes = width * channels * itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if height == 0 or width == 0 or step < row_bytes or data.size < step * (height - 1) + row_bytes:
        raise ImageEncodingError(
            f"image message is malformed ({width}x{height} {encoding}, step {step}, "
            f"{data.size} bytes of data); check the publisher's height, width and step"
        )
    if step == row_bytes:  # the common case: a view, no copy yet
        rows = data[: height * row_bytes].reshape(height, row_bytes)
    else:  # padded rows: copy without the padding
        rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(step, 1))
    pixels: np.ndarray = np.ascontiguousarray(rows).view(dtype)
    if itemsize == 2:
        big_endian = bool(msg.is_bigendian)
        pixels = pixels.view(pixels.dtype.newbyteorder(">" if big_endian else "<"))
        pixels = (pixels >> 8).astype(np.uint8)
    pixels = pixels.reshape(height, width, channels) if channels > 1 else pixels.reshape(height, width)
    if conversion is None:
        return pixels if not writable or (pixels.flags.writeable and pixels.base is None) else pixels.copy()
    return cv2.cvtColor(pixels, conversion)


def image_header(raw: bytes) -> tuple[int, int, int]:
    """(stamp in ns, width, height) of a raw CDR ``sensor_msgs/msg/Image``, without decoding
    its pixels (rosbags maps ``data`` onto the buffer: no copy)."""
    msg: Any = TYPESTORE.deserialize_cdr(raw, IMAGE_TYPE)
    return stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec), int(msg.width), int(msg.height)


def decode_image(raw: bytes, *, writable: bool = True) -> tuple[int, np.ndarray]:
    """Raw CDR ``sensor_msgs/msg/Image`` -> (stamp in ns, BGR array); see ``image_to_bgr``."""
    msg: Any = TYPESTORE.deserialize_cdr(raw, IMAGE_TYPE)
    return stamp_to_ns(msg.header.stamp.sec, msg.header.stamp.nanosec), image_to_bgr(msg, writable=writable)


def fit_width(image: np.ndarray, width: int) -> np.ndarray:
    """``image`` scaled down (same aspect) to at most ``width`` pixels wide; as is when narrower."""
    height, current = image.shape[:2]
    if current <= width:
        return image
    # Linear, not area: every frame is scaled (for the timeline's store), and INTER_AREA took
    # 3–7.5 ms for a KITTI frame here against 0.3–0.6 ms; at half size the difference does not show.
    size = (width, max(1, round(height * width / current)))
    return cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)


def header(stamp_ns: int, frame_id: str) -> Any:
    """A rosbags ``std_msgs/msg/Header``, for the messages this project serializes itself."""
    sec, nanosec = ns_to_stamp(stamp_ns)
    return _Header(stamp=_Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def encode_image(image: np.ndarray, stamp_ns: int, frame_id: str) -> bytes:
    """A uint8 mono (H×W) or BGR (H×W×3) array -> raw CDR ``sensor_msgs/msg/Image``.

    rosbags serializes the fields before ``data`` (``data`` left empty: its CDR ends with the
    sequence's 4-byte length, 0), and the pixels follow the true length in one copy: a frame
    went through three copies of its 1.4 MB in ``serialize_cdr`` and ``bytes()`` (1 ms a frame)."""
    image = np.ascontiguousarray(image)
    if image.ndim == 2:
        encoding, channels = "mono8", 1
    else:
        encoding, channels = "bgr8", 3
    height, width = image.shape[:2]
    msg = _Image(
        header=header(stamp_ns, frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels,
        data=_NO_PIXELS,
    )
    fields = TYPESTORE.serialize_cdr(msg, IMAGE_TYPE, little_endian=True)  # as the length below
    return b"".join((fields[:-4], image.nbytes.to_bytes(4, "little"), image.reshape(-1).data))
