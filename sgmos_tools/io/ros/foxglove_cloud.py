"""foxglove.PointCloud (protobuf, as Foxglove's own recorders write it to MCAP) read as a PointCloud2.

The message is small and fixed, so it is parsed from the protobuf wire format directly (no protobuf runtime)::

    PointCloud { Timestamp timestamp = 1; string frame_id = 2; Pose pose = 3; fixed32 point_stride = 4;
                 repeated PackedElementField fields = 5; bytes data = 6; }
    PackedElementField { string name = 1; fixed32 offset = 2; NumericType type = 3; }
    NumericType: UINT8 = 1, INT8 = 2, UINT16 = 3, INT16 = 4, UINT32 = 5, INT32 = 6, FLOAT32 = 7, FLOAT64 = 8
    Timestamp { int64 seconds = 1; int32 nanos = 2; }

Points are taken in the cloud's own frame (``pose``, the cloud's origin in ``frame_id``, is not applied), little
endian, unorganised. :func:`encode_pointcloud` writes the same message (tests and fixtures).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

from .pointcloud2 import INT8, INT16, INT32, UINT8, UINT16, UINT32, PointField

SCHEMA_NAME = "foxglove.PointCloud"
# foxglove NumericType -> sensor_msgs/PointField datatype (the numbering differs)
_NUMERIC: dict[int, int] = {1: UINT8, 2: INT8, 3: UINT16, 4: INT16, 5: UINT32, 6: INT32, 7: 7, 8: 8}
_TO_NUMERIC = {v: k for k, v in _NUMERIC.items()}


class ProtobufError(ValueError):
    """The bytes are not a well-formed foxglove.PointCloud."""


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    out = shift = 0
    while True:
        if pos >= len(buf) or shift > 63:
            raise ProtobufError("truncated varint")
        b = buf[pos]
        pos += 1
        out |= (b & 0x7F) << shift
        if not b & 0x80:
            return out, pos
        shift += 7


def _fields(buf: bytes) -> list[tuple[int, Any]]:
    """(field number, value) pairs: ints for varint / fixed, bytes for length-delimited."""
    out: list[tuple[int, Any]] = []
    pos = 0
    while pos < len(buf):
        val: int | bytes
        key, pos = _varint(buf, pos)
        num, wire = key >> 3, key & 7
        if wire == 0:
            val, pos = _varint(buf, pos)
        elif wire == 1:
            val, pos = int.from_bytes(buf[pos : pos + 8], "little"), pos + 8
        elif wire == 2:
            n, pos = _varint(buf, pos)
            val, pos = bytes(buf[pos : pos + n]), pos + n
        elif wire == 5:
            val, pos = int.from_bytes(buf[pos : pos + 4], "little"), pos + 4
        else:
            raise ProtobufError(f"unsupported wire type {wire}")
        if pos > len(buf):
            raise ProtobufError("field runs past the end of the message")
        out.append((num, val))
    return out


def _signed(v: int, bits: int) -> int:
    return v - (1 << bits) if v >= 1 << (bits - 1) else v


@dataclass
class _Stamp:
    sec: int = 0
    nanosec: int = 0


@dataclass
class _Header:
    stamp: _Stamp = field(default_factory=_Stamp)
    frame_id: str = ""


@dataclass
class FoxgloveCloud:
    """A foxglove.PointCloud with the attributes of a PointCloud2, so :func:`decode_cloud` reads it."""

    header: _Header
    fields: list[PointField]
    point_step: int
    data: bytes
    height: int = 1
    is_bigendian: bool = False
    is_dense: bool = False

    @property
    def width(self) -> int:
        return len(self.data) // self.point_step if self.point_step else 0

    @property
    def row_step(self) -> int:
        return self.width * self.point_step


def _timestamp(buf: bytes) -> _Stamp:
    st = _Stamp()
    for num, val in _fields(buf):
        if num == 1:
            st.sec = _signed(val, 64)
        elif num == 2:
            st.nanosec = _signed(val, 32)
    return st


def decode_pointcloud(buf: bytes) -> FoxgloveCloud:
    """Parse a serialised foxglove.PointCloud."""
    header, fields, stride, data = _Header(), [], 0, b""
    for num, val in _fields(buf):
        if num == 1:
            header.stamp = _timestamp(val)
        elif num == 2:
            header.frame_id = val.decode("utf-8", "replace")
        elif num == 4:
            stride = int(val)
        elif num == 5:
            f = dict(_fields(val))
            name = f.get(1, b"").decode("utf-8", "replace")
            if f.get(3, 0) not in _NUMERIC:
                raise ProtobufError(f"field {name!r} has unknown NumericType {f.get(3, 0)}")
            fields.append(PointField(name, int(f.get(2, 0)), _NUMERIC[f[3]], 1))
        elif num == 6:
            data = val
    if stride <= 0:
        raise ProtobufError("point_stride is 0")
    return FoxgloveCloud(header, fields, stride, data)


def timestamp_ns(buf: bytes) -> int | None:
    """The message's timestamp in ns, reading only up to it (for ordering without decoding the points)."""
    try:
        for num, val in _fields(buf):
            if num == 1:
                st = _timestamp(val)
                return st.sec * 1_000_000_000 + st.nanosec
    except ProtobufError:
        return None
    return None


def _key(num: int, wire: int) -> bytes:
    return _enc_varint(num << 3 | wire)


def _enc_varint(v: int) -> bytes:
    out = bytearray()
    v &= (1 << 64) - 1
    while True:
        b = v & 0x7F
        v >>= 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def _lendelim(num: int, payload: bytes) -> bytes:
    return _key(num, 2) + _enc_varint(len(payload)) + payload


def encode_pointcloud(fields: list[PointField], point_step: int, data: bytes, stamp_ns: int, frame_id: str) -> bytes:
    """Serialise a foxglove.PointCloud (little-endian data; every field's count must be 1)."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    ts = _key(1, 0) + _enc_varint(sec) + _key(2, 0) + _enc_varint(nsec)
    out = _lendelim(1, ts) + _lendelim(2, frame_id.encode()) + _key(4, 5) + struct.pack("<I", point_step)
    for f in fields:
        if f.count != 1:
            raise ValueError(f"foxglove.PointCloud has no count: field {f.name!r} has count {f.count}")
        body = _lendelim(1, f.name.encode()) + _key(2, 5) + struct.pack("<I", f.offset)
        body += _key(3, 0) + _enc_varint(_TO_NUMERIC[f.datatype])
        out += _lendelim(5, body)
    return out + _lendelim(6, data)
