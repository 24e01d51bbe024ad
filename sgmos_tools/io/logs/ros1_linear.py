"""A linear reader for ROS 1 bags (format 2.0) that rosbags cannot open: unindexed or cut short (a recorder killed).

Reads records front to back (connections and messages, inside chunks or not, chunks uncompressed, bz2 or lz4)
and stops at the first damaged record; what was read before it is served, the damage is reported.
"""

from __future__ import annotations

import bz2
import io
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG, OP_CHUNK, OP_CONN = 0x02, 0x05, 0x07


class DamagedBagError(Exception):
    """The bag ends or is corrupt here."""


def _read_exact(f: IO[bytes], n: int) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise DamagedBagError(f"file ends {n - len(data)} bytes into a record")
    return data


def _fields(header: bytes) -> dict[str, bytes]:
    out, pos = {}, 0
    while pos + 4 <= len(header):
        (n,) = struct.unpack_from("<i", header, pos)
        pos += 4
        if n < 0 or pos + n > len(header):
            raise DamagedBagError("bad record header")
        name, _, value = header[pos : pos + n].partition(b"=")
        out[name.decode("latin-1")] = value
        pos += n
    return out


def _records(f: IO[bytes], end: int | None = None) -> Iterator[tuple[dict[str, bytes], bytes]]:
    while end is None or f.tell() < end:
        head = f.read(4)
        if not head:
            return
        if len(head) < 4:
            raise DamagedBagError("file ends inside a record length")
        (hlen,) = struct.unpack("<i", head)
        if hlen <= 0 or hlen > 1 << 24:
            raise DamagedBagError(f"implausible record header length {hlen}")
        fields = _fields(_read_exact(f, hlen))
        (dlen,) = struct.unpack("<i", _read_exact(f, 4))
        if dlen < 0:
            raise DamagedBagError(f"negative record data length {dlen}")
        data = f.read(dlen)
        if len(data) < dlen:
            if fields.get("op", b"\x00")[0] == OP_CHUNK and fields.get("compression") == b"none":
                yield fields, data  # an uncompressed chunk cut short: its complete messages are still good
            raise DamagedBagError(f"file ends {dlen - len(data)} bytes into a record")
        yield fields, data


def _decompress(kind: bytes, data: bytes) -> bytes:
    if kind == b"none":
        return data
    if kind == b"bz2":
        return bz2.decompress(data)
    if kind == b"lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise DamagedBagError(f"unknown chunk compression {kind!r}")


class Ros1LinearBackend:
    """Same interface as :class:`~sgmos_tools.io.logs.rosbag.RosbagBackend`; no summary, so counts come from a pass."""

    kind = "ros1-bag"

    def __init__(self, path: Path, warnings: list[str]) -> None:
        self.path = path
        self.warnings = warnings
        self.summary = None
        self._types: dict[str, str] = {}  # conn id -> type
        from rosbags.typesys import Stores, get_typestore

        self._ts = get_typestore(Stores.ROS1_NOETIC)  # its own store: the bag's definitions get registered
        with path.open("rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise DamagedBagError("not a ROS 1 bag (format 2.0)")

    def _warn(self, text: str) -> None:
        msg = f"{self.path.name}: {text}"
        if msg not in self.warnings:
            self.warnings.append(msg)

    def topic_counts(self) -> None:
        return None

    def time_range_ns(self) -> None:
        return None

    def _register(self, fields: dict[str, bytes], data: bytes) -> tuple[str, str]:
        conn = _fields(data)
        topic = (conn.get("topic") or fields.get("topic", b"")).decode()
        typ = conn.get("type", b"?").decode()
        ros2_name = typ.replace("/", "/msg/", 1) if "/msg/" not in typ else typ
        if ros2_name not in self._ts.fielddefs and conn.get("message_definition"):
            from rosbags.typesys import get_types_from_msg

            self._ts.register(get_types_from_msg(conn["message_definition"].decode(), ros2_name))
        return topic, ros2_name

    def messages(self, topics: set[str] | None = None) -> Iterator[tuple[str, str, int, bytes, Any]]:
        conns: dict[bytes, tuple[str, str]] = {}
        try:
            with self.path.open("rb") as f:
                f.seek(len(MAGIC))
                pending = [_records(f)]
                while pending:
                    try:
                        fields, data = next(pending[-1])
                    except StopIteration:
                        pending.pop()
                        continue
                    op = fields.get("op", b"\x00")[0]
                    if op == OP_CONN:
                        conns[fields["conn"]] = self._register(fields, data)
                    elif op == OP_CHUNK:
                        inner = io.BytesIO(_decompress(fields.get("compression", b"none"), data))
                        pending.append(_records(inner))
                    elif op == OP_MSG and fields.get("conn") in conns:
                        topic, typ = conns[fields["conn"]]
                        if topics is None or topic in topics:
                            sec, nsec = struct.unpack("<II", fields["time"])
                            yield topic, typ, sec * 1_000_000_000 + nsec, data, typ
        except (DamagedBagError, OSError, ValueError, struct.error, KeyError) as e:
            self._warn(f"cut short or corrupt ({type(e).__name__}: {e}); read up to the damage")

    def decode(self, data: bytes, handle: Any) -> Any:
        return self._ts.deserialize_ros1(data, handle)

    def encoding(self, handle: Any) -> str:
        return "ros1"

    def close(self) -> None:
        pass
