"""Plain CDR (XCDR1, what ROS 2 puts on the wire) for the messages the bus handles as raw bytes.

Only what ``sensor_msgs/Image`` and ``PointCloud2`` need: 8- and 32-bit integers, strings and
byte sequences, each aligned to its size from the end of the 4-byte encapsulation header.
rosbags' general CDR code cost the student's process 0.12 s of imports at start, and its
deserializer copies a frame's 1.4 MB, which with the HAL's own copy for the student came to
about 1 ms a frame; a byte sequence read here is a view of the message's buffer.
"""

from __future__ import annotations

import struct

import numpy as np

from ..types import ns_to_stamp, stamp_to_ns

_HEADER_LE = b"\x00\x01\x00\x00"
"""Encapsulation kind CDR_LE and two option bytes."""
_KINDS = {b"\x00\x00": ">", b"\x00\x01": "<"}  # CDR_BE, CDR_LE


class CdrWriter:
    """Little-endian CDR, field after field."""

    def __init__(self) -> None:
        self._buffer = bytearray(_HEADER_LE)

    def _align(self, size: int) -> None:
        self._buffer += bytes(-(len(self._buffer) - len(_HEADER_LE)) % size)

    def uint8(self, value: int) -> None:
        self._buffer.append(value)

    def uint32(self, value: int) -> None:
        self._align(4)
        self._buffer += struct.pack("<I", value)

    def int32(self, value: int) -> None:
        self._align(4)
        self._buffer += struct.pack("<i", value)

    def string(self, value: str) -> None:
        encoded = value.encode()
        self.uint32(len(encoded) + 1)  # the length counts the terminating NUL
        self._buffer += encoded + b"\x00"

    def octets(self, data: bytes | memoryview) -> None:
        """A ``uint8[]``: its length, then the bytes."""
        self.uint32(len(data))
        self._buffer += data

    def header(self, stamp_ns: int, frame_id: str) -> None:
        """A ``std_msgs/Header``."""
        sec, nanosec = ns_to_stamp(stamp_ns)
        self.int32(sec)
        self.uint32(nanosec)
        self.string(frame_id)

    def getvalue(self) -> bytes:
        return bytes(self._buffer)


class CdrReader:
    """CDR of either byte order, field after field; ValueError when the bytes end early or are
    not plain CDR."""

    def __init__(self, raw: bytes) -> None:
        order = _KINDS.get(bytes(raw[:2])) if len(raw) >= len(_HEADER_LE) else None
        if order is None:
            raise ValueError(f"not a plain CDR message (encapsulation {bytes(raw[:4]).hex() or 'missing'})")
        self._raw = raw
        self._position = len(_HEADER_LE)
        self._uint32 = struct.Struct(order + "I")
        self._int32 = struct.Struct(order + "i")

    def _take(self, size: int, alignment: int = 1) -> int:
        """The offset of the next ``size`` bytes, aligned; moves past them."""
        start = self._position + (-(self._position - len(_HEADER_LE)) % alignment)
        if start + size > len(self._raw):
            raise ValueError(f"the message ends after {len(self._raw)} bytes, in the middle of a field")
        self._position = start + size
        return start

    def uint8(self) -> int:
        return self._raw[self._take(1)]

    def uint32(self) -> int:
        value: int = self._uint32.unpack_from(self._raw, self._take(4, 4))[0]
        return value

    def int32(self) -> int:
        value: int = self._int32.unpack_from(self._raw, self._take(4, 4))[0]
        return value

    def string(self) -> str:
        size = self.uint32()
        start = self._take(size)
        try:
            return bytes(self._raw[start : start + max(size - 1, 0)]).decode()
        except UnicodeDecodeError as err:
            raise ValueError(f"a string field is not UTF-8 ({err})") from err

    def header(self) -> tuple[int, str]:
        """A ``std_msgs/Header``: (stamp in ns, frame id)."""
        sec = self.int32()
        return stamp_to_ns(sec, self.uint32()), self.string()

    def octets(self) -> np.ndarray:
        """A ``uint8[]``, as a view of the message's bytes (read-only, as ``bytes`` are)."""
        size = self.uint32()
        return np.frombuffer(self._raw, np.uint8, count=size, offset=self._take(size))
