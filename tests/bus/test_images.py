"""Image decoding of every supported encoding, row padding, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image

from visual_odom.bagtools._typestore import TYPESTORE, header
from visual_odom.bus.images import decode_image, encode_image, read_image
from visual_odom.errors import ImageEncodingError

RNG = np.random.default_rng(0)
BGR = RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)
GRAY = RNG.integers(0, 256, (5, 7), dtype=np.uint8)


def _raw_image(pixels: np.ndarray, encoding: str, padding: int = 0, big_endian: bool = False) -> bytes:
    """A real rclpy Image, serialized by rclpy: what a publisher puts on the wire."""
    height, width = pixels.shape[:2]
    rows = pixels.reshape(height, -1).view(np.uint8)
    padded = np.zeros((height, rows.shape[1] + padding), np.uint8)
    padded[:, : rows.shape[1]] = rows
    msg = Image(
        height=height, width=width, encoding=encoding, is_bigendian=int(big_endian), step=padded.shape[1]
    )
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.data = padded.tobytes()
    return serialize_message(msg)


def _decode(raw: bytes) -> np.ndarray:
    return decode_image(raw)[1]


@pytest.mark.parametrize("padding", [0, 3])
@pytest.mark.parametrize(
    ("encoding", "pixels", "expected"),
    [
        ("bgr8", BGR, BGR),
        ("8UC3", BGR, BGR),
        ("rgb8", BGR[:, :, ::-1].copy(), BGR),
        ("bgra8", np.dstack([BGR, np.full(GRAY.shape, 9, np.uint8)]), BGR),
        ("rgba8", np.dstack([BGR[:, :, ::-1], np.full(GRAY.shape, 9, np.uint8)]), BGR),
        ("mono8", GRAY, np.dstack([GRAY] * 3)),
        ("8UC1", GRAY, np.dstack([GRAY] * 3)),
        ("mono16", GRAY.astype(np.uint16) << 8, np.dstack([GRAY] * 3)),
    ],
)
def test_every_encoding_decodes_to_bgr(
    encoding: str, pixels: np.ndarray, expected: np.ndarray, padding: int
) -> None:
    image = _decode(_raw_image(pixels, encoding, padding))
    assert image.dtype == np.uint8 and image.shape == expected.shape
    np.testing.assert_array_equal(image, expected)
    image[0, 0] = 0  # the caller may modify what it gets


def test_big_endian_mono16() -> None:
    pixels = (GRAY.astype(np.uint16) << 8).astype(">u2")
    np.testing.assert_array_equal(_decode(_raw_image(pixels, "mono16", big_endian=True))[:, :, 0], GRAY)


def test_unsupported_encoding_is_a_clear_error() -> None:
    with pytest.raises(ImageEncodingError, match=r"'yuv422'.*publish one of"):
        _decode(_raw_image(GRAY, "yuv422"))


def test_truncated_data_is_a_clear_error() -> None:
    msg = Image(height=5, width=7, encoding="bgr8", step=21)
    msg.data = bytes(50)
    with pytest.raises(ImageEncodingError, match="malformed"):
        _decode(serialize_message(msg))


@pytest.mark.parametrize("pixels", [BGR, GRAY])
def test_encoded_images_are_what_rclpy_reads(pixels: np.ndarray) -> None:
    raw = encode_image(pixels, 7_000_000_123, "cam")
    msg = deserialize_message(raw, Image)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (7, 123, "cam")
    assert msg.encoding == ("bgr8" if pixels.ndim == 3 else "mono8")
    np.testing.assert_array_equal(np.frombuffer(bytes(msg.data), np.uint8).reshape(pixels.shape), pixels)
    stamp_ns, decoded = decode_image(raw)
    assert stamp_ns == 7_000_000_123
    np.testing.assert_array_equal(decoded, pixels if pixels.ndim == 3 else np.dstack([pixels] * 3))


@pytest.mark.parametrize("frame_id", ["", "c", "ca", "cam", "camera_0"])
@pytest.mark.parametrize("shape", [(3, 5), (3, 5, 3), (2, 7, 3)])
def test_encoded_images_are_byte_for_byte_rosbags_own(frame_id: str, shape: tuple[int, ...]) -> None:
    """The fields before ``data`` are serialized without it, so the whole message is checked
    against rosbags' serializer of the full message, for frame ids of every CDR padding.
    (Not against rclpy's: Fast CDR leaves padding bytes as it found them.)"""
    pixels = np.arange(np.prod(shape), dtype=np.uint8).reshape(shape)
    channels = 3 if len(shape) == 3 else 1
    msg = TYPESTORE.types["sensor_msgs/msg/Image"](
        header=header(7_000_000_123, frame_id),
        height=shape[0],
        width=shape[1],
        encoding="bgr8" if channels == 3 else "mono8",
        is_bigendian=0,
        step=shape[1] * channels,
        data=pixels.reshape(-1),
    )
    expected = bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    assert encode_image(pixels, 7_000_000_123, frame_id) == expected
    wider = np.repeat(pixels, 2, axis=1)[:, ::2]  # the same pixels, not contiguous
    assert not wider.flags.c_contiguous and encode_image(wider, 7_000_000_123, frame_id) == expected


def test_the_fields_of_either_byte_order_are_read_and_the_pixels_are_not_copied() -> None:
    """What a big-endian host's publisher would send (rosbags serializes it), read as the
    little-endian one rclpy sends; a frame only looked at stays a view of the message."""
    msg = TYPESTORE.types["sensor_msgs/msg/Image"](
        header=header(7_000_000_123, "camera_0"),
        height=5,
        width=7,
        encoding="bgr8",
        is_bigendian=0,
        step=21,
        data=BGR.reshape(-1),
    )
    for little_endian in (True, False):
        raw = bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Image", little_endian=little_endian))
        fields = read_image(raw)
        assert fields[:7] == (7_000_000_123, "camera_0", 5, 7, "bgr8", 0, 21)
        stamp_ns, image = decode_image(raw, writable=False)
        np.testing.assert_array_equal(image, BGR)
        assert stamp_ns == 7_000_000_123 and np.shares_memory(image, np.frombuffer(raw, np.uint8))
    assert decode_image(raw)[1].flags.writeable  # the caller's own copy


@pytest.mark.parametrize(
    ("raw", "says"),
    [
        (b"", "encapsulation missing"),
        (b"\x00\x07\x00\x00" + bytes(40), "encapsulation 00070000"),
        (encode_image(GRAY, 1, "cam")[:30], "ends after 30 bytes"),
        (encode_image(GRAY, 1, "cam")[:-5], "ends after"),
    ],
    ids=["empty", "xcdr2", "cut-in-the-fields", "cut-in-the-pixels"],
)
def test_bytes_that_are_not_an_image_message_are_a_clear_error(raw: bytes, says: str) -> None:
    with pytest.raises(ImageEncodingError, match=f"not a sensor_msgs/Image message .*{says}"):
        decode_image(raw)
