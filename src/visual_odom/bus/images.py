"""Image messages as raw CDR bytes <-> numpy arrays.

Frames are 1.4 MB: rclpy's message classes copy ``data`` element by element, so every image
crosses the bus serialized (rclpy's raw publish/subscribe) and is (de)serialized here in plain
CDR (``_cdr``): a received frame's pixels are a view of the message's bytes until a caller
asks for its own copy.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from ..errors import ImageEncodingError
from ._cdr import CdrReader, CdrWriter


class ImageMessage(NamedTuple):
    """A ``sensor_msgs/Image`` read from raw CDR; ``data`` is a view of its (immutable) bytes."""

    stamp_ns: int
    frame_id: str
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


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


def _to_bgr(msg: ImageMessage, *, writable: bool) -> np.ndarray:
    """A new H×W×3 uint8 BGR array of the image's pixels.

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


def read_image(raw: bytes) -> ImageMessage:
    """The fields of a raw CDR ``sensor_msgs/msg/Image``, its pixels not copied; an
    ImageEncodingError when the bytes are not one."""
    try:
        reader = CdrReader(raw)
        stamp_ns, frame_id = reader.header()
        height, width, encoding = reader.uint32(), reader.uint32(), reader.string()
        is_bigendian, step = reader.uint8(), reader.uint32()
        return ImageMessage(stamp_ns, frame_id, height, width, encoding, is_bigendian, step, reader.octets())
    except ValueError as err:
        raise ImageEncodingError(f"not a sensor_msgs/Image message ({err}); publish one") from err


def image_header(raw: bytes) -> tuple[int, int, int]:
    """(stamp in ns, width, height) of a raw CDR ``sensor_msgs/msg/Image``."""
    msg = read_image(raw)
    return msg.stamp_ns, msg.width, msg.height


def decode_image(raw: bytes, *, writable: bool = True) -> tuple[int, np.ndarray]:
    """Raw CDR ``sensor_msgs/msg/Image`` -> (stamp in ns, BGR array); see ``_to_bgr``."""
    msg = read_image(raw)
    return msg.stamp_ns, _to_bgr(msg, writable=writable)


def fit_width(image: np.ndarray, width: int) -> np.ndarray:
    """``image`` scaled down (same aspect) to at most ``width`` pixels wide; as is when narrower."""
    height, current = image.shape[:2]
    if current <= width:
        return image
    # Linear, not area: every frame is scaled (for the timeline's store), and INTER_AREA took
    # 3–7.5 ms for a KITTI frame here against 0.3–0.6 ms; at half size the difference does not show.
    size = (width, max(1, round(height * width / current)))
    return cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)


def encode_image(image: np.ndarray, stamp_ns: int, frame_id: str) -> bytes:
    """A uint8 mono (H×W) or BGR (H×W×3) array -> raw CDR ``sensor_msgs/msg/Image``: the fields,
    then the pixels in one copy."""
    image = np.ascontiguousarray(image)
    channels = 1 if image.ndim == 2 else 3
    height, width = image.shape[:2]
    fields = CdrWriter()
    fields.header(stamp_ns, frame_id)
    fields.uint32(height)
    fields.uint32(width)
    fields.string("mono8" if channels == 1 else "bgr8")
    fields.uint8(0)  # is_bigendian
    fields.uint32(width * channels)  # step
    fields.uint32(image.nbytes)  # data's length, then data
    return b"".join((fields.getvalue(), image.reshape(-1).data))
