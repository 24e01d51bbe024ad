"""The files a store promises, their content digests recorded at write time, and checked reads of them.

Every file the store writer (and the predictions writer) writes is recorded, as it is written, in an append-only
``digests.jsonl`` in its folder: one JSON line ``{"f": relative path, "size": bytes, "digest": "crc32:..."}`` per
write, the last line of a path winning. Appending a line per file costs one small write and keeps the record right
across kill -9 and across processes (each line is one O_APPEND write); a line cut short by a kill is skipped, and
the writer and `segment` compact the journal (one sorted line a file) when they finish.
CRC-32 is enough to catch an interrupted copy, a flipped block or a foreign file, and is cheap enough to compute
on every write and check on every read (zlib's releases the GIL, so worker threads hash in parallel).

Stores written before digests were recorded have no ``digests.jsonl``: they open and verify by shapes, dtypes and
sizes only.
"""

from __future__ import annotations

import io
import json
import os
import threading
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreDamagedError
from ..io.atomic import atomic_write_bytes, atomic_write_text

DIGEST_FILE = "digests.jsonl"
ALGORITHM = "crc32"


def digest(data: bytes | memoryview) -> str:
    """The content digest recorded for ``data`` (algorithm-prefixed, so another one can follow)."""
    return f"{ALGORITHM}:{zlib.crc32(data) & 0xFFFFFFFF:08x}"


def npy_bytes(array: np.ndarray) -> bytes:
    """The bytes ``np.save`` writes for ``array`` (the same as writing it to a file), to hash and write at once."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


Record = tuple[int, str]  # (size in bytes, digest)


class DigestJournal:
    """Records the size and digest of each file written into ``folder`` (thread- and process-safe appends)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / DIGEST_FILE
        self._lock = threading.Lock()

    def record(self, rel: str, data: bytes | memoryview) -> None:
        """Append the record of ``rel`` (relative to the folder) holding ``data``; the line starts with a newline
        too, so that a line a kill cut short never swallows the next record."""
        line = "\n" + json.dumps({"f": rel, "size": len(data), "digest": digest(data)}, separators=(",", ":")) + "\n"
        with self._lock:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            try:
                os.write(fd, line.encode())
            finally:
                os.close(fd)

    def write(self, rel: str, data: bytes) -> None:
        """Write ``data`` atomically to ``folder/rel`` and record it."""
        atomic_write_bytes(self.folder / rel, data)
        self.record(rel, data)

    def rewrite(self, records: dict[str, Record]) -> None:
        """Replace the journal by ``records`` (one line each, atomically): compacts it and drops wiped files."""
        text = "".join(
            json.dumps({"f": f, "size": s, "digest": d}, separators=(",", ":")) + "\n"
            for f, (s, d) in sorted(records.items())
        )
        atomic_write_text(self.path, text)

    def compact(self) -> None:
        """Rewrite the journal one sorted line a file (the same bytes every run); nothing when it holds no record."""
        got = read_digests(self.folder)
        if got and got[0]:
            self.rewrite(got[0])

    def clear(self) -> None:
        self.path.unlink(missing_ok=True)


def read_digests(folder: str | Path) -> tuple[dict[str, Record], int] | None:
    """The records of ``folder`` (last line of each path wins) and how many lines were unreadable; None when the
    folder has no digest journal (written before digests were recorded)."""
    path = Path(folder) / DIGEST_FILE
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError:
        return {}, 1
    records: dict[str, Record] = {}
    bad = 0
    for line in raw.splitlines():
        if not line.strip():
            continue
        try:
            e = json.loads(line)
            f, size, dig = e["f"], e["size"], e["digest"]
            if not (isinstance(f, str) and isinstance(size, int) and isinstance(dig, str)):
                raise TypeError
        except (ValueError, KeyError, TypeError, UnicodeDecodeError):
            bad += 1
            continue
        records[f] = (size, dig)
    return records, bad


@dataclass(frozen=True)
class Expect:
    """What a file must hold: an .npy array of ``shape`` and ``dtype``, or raw little-endian records of ``per``
    items of ``dtype`` each, one per point, of which there are ``count`` (None: any number), or text (``dtype``
    None)."""

    dtype: str | None
    shape: tuple[int, ...] | None = None
    count: int | None = None
    npy: bool = True
    per: int = 1
    what: str = "values"


def npy_header(data: bytes | memoryview) -> tuple[tuple[int, ...], np.dtype, int]:
    """(shape, dtype, data offset) of .npy bytes; ValueError when it is no .npy file numpy reads."""
    f = io.BytesIO(bytes(data[:4096]))
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
    elif version in ((2, 0), (3, 0)):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise ValueError(f"unsupported .npy version {version}")
    if fortran and len(shape) > 1:
        raise ValueError("Fortran-ordered array")
    if dtype.hasobject:
        raise ValueError("holds Python objects")
    return tuple(int(s) for s in shape), dtype, f.tell()


def problem(data: bytes | memoryview, expect: Expect, record: Record | None) -> str | None:
    """What is wrong with the bytes of a file against what it must hold and its record (None: nothing); the
    file's own structure first (the more telling message), then its recorded size and digest."""
    why = _structure(data, expect)
    if why is not None or record is None:
        return why
    size, dig = record
    if len(data) != size:
        return f"is {len(data)} bytes, {size} were written (cut short or replaced)"
    if dig.startswith(f"{ALGORITHM}:") and digest(data) != dig:
        return "content differs from what was written (digest mismatch)"
    return None


def _structure(data: bytes | memoryview, expect: Expect) -> str | None:
    if expect.dtype is None:
        return None
    if not expect.npy:
        item = np.dtype(expect.dtype).itemsize * expect.per
        if len(data) % item:
            return f"size {len(data)} bytes is not a multiple of {item} (cut short?)"
        if expect.count is not None and len(data) != expect.count * item:
            return f"has {len(data) // item} {expect.what} but the scan has {expect.count} points"
        return None
    return npy_problem(data[:4096], len(data), expect)


def npy_problem(head: bytes | memoryview, size: int, expect: Expect) -> str | None:
    """What is wrong with an .npy file of ``size`` bytes that starts with ``head`` (None: nothing)."""
    if size == 0:
        return "is empty (0 bytes)"
    try:
        shape, dtype, offset = npy_header(head)
    except (ValueError, EOFError, SyntaxError, TypeError) as e:
        text = str(e).splitlines()[0] if str(e) else type(e).__name__
        return f"is not a readable .npy file ({text})"
    if expect.dtype is not None and dtype != np.dtype(expect.dtype):
        return f"holds {dtype} values, expected {np.dtype(expect.dtype)}"
    if expect.shape is not None and shape != expect.shape:
        return f"has shape {shape}, expected {expect.shape}"
    want = offset + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if size < want:
        return f"is {size} bytes, its header promises {want} (cut short)"
    if size > want:
        return f"is {size} bytes, its header promises {want} (trailing bytes)"
    return None


def read_checked(
    path: Path, expect: Expect, record: Record | None, rebuild: str | None, *, check_content: bool = True
) -> bytes:
    """The bytes of ``path`` after checking them (size, digest, header, shape, dtype); a StoreDamagedError naming
    the file, the problem and the rebuilding command otherwise."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise StoreDamagedError(path, "missing", rebuild) from None
    except IsADirectoryError:
        raise StoreDamagedError(path, "is a folder, expected a file", rebuild) from None
    except OSError as e:
        raise StoreDamagedError(path, f"unreadable ({e.strerror})", rebuild) from None
    why = problem(data, expect, record if check_content else None)
    if why is not None:
        raise StoreDamagedError(path, why, rebuild)
    return data


def load_npy(path: Path, expect: Expect, record: Record | None, rebuild: str | None) -> np.ndarray:
    """The array of a checked .npy file (a fresh writable copy)."""
    data = read_checked(path, expect, record, rebuild)
    shape, dtype, offset = npy_header(data)
    return (
        np.frombuffer(data, dtype=dtype, offset=offset, count=int(np.prod(shape, dtype=np.int64))).reshape(shape).copy()
    )


def mmap_npy(path: Path, expect: Expect, rebuild: str | None) -> np.ndarray:
    """A read-only memory map of a .npy file after checking its header, shape, dtype and size (not its content:
    that would read the whole file, which a memory map is there to avoid)."""
    try:
        with path.open("rb") as f:
            head = f.read(4096)
            size = os.fstat(f.fileno()).st_size
    except FileNotFoundError:
        raise StoreDamagedError(path, "missing", rebuild) from None
    except OSError as e:
        raise StoreDamagedError(path, f"unreadable ({e.strerror})", rebuild) from None
    why = npy_problem(head, size, expect)
    if why is not None:
        raise StoreDamagedError(path, why, rebuild)
    return np.load(path, mmap_mode="r")


def source_arg(manifest: dict[str, Any]) -> str:
    """The input a store was made from, as `preprocess` takes it (SOURCE when the manifest does not say)."""
    params = manifest.get("params")
    src = params.get("source") if isinstance(params, dict) else None
    if isinstance(src, dict) and isinstance(src.get("path"), str):
        return src["path"]
    return src if isinstance(src, str) and src else "SOURCE"


def preprocess_command(root: Path, manifest: dict[str, Any] | None, *, extra: str = "") -> str:
    """The command that rewrites a store's damaged scan files: `preprocess` resumes and rebuilds them."""
    m = manifest or {}
    cmd = f"sgmos-tools preprocess {source_arg(m)} --out {root}"
    params = m.get("params")
    poses = params.get("poses") if isinstance(params, dict) else None
    if isinstance(poses, str) and poses != "auto":
        cmd += f" --poses {poses}"
    sensor = m.get("sensor")
    if isinstance(sensor, dict) and isinstance(sensor.get("name"), str):
        cmd += f" --sensor {sensor['name']}"
    return f"`{cmd}{extra}` (with the options it was made with)"


# kind -> (folder, extension) of the per-scan files
SCAN_FILES: dict[str, tuple[str, str]] = {
    "range": ("range", ".npy"),
    "index": ("index", ".npy"),
    "pixels": ("pixels", ".npy"),
    "points": ("points", ".bin"),
    "raw_points": ("raw_points", ".bin"),
    "point_times": ("point_times", ".npy"),
    "labels": ("labels", ".label"),
}


def scan_file(kind: str, name: str) -> str:
    """The path of scan ``name``'s file of ``kind`` relative to the store."""
    sub, ext = SCAN_FILES[kind]
    return f"{sub}/{name}{ext}"


def scan_expect(kind: str, H: int, W: int, n: int) -> Expect:
    """What scan file ``kind`` of a scan with ``n`` points in an H x W image must hold."""
    return {
        "range": Expect("<f4", (5, H, W)),
        "index": Expect("<i4", (H, W)),
        "pixels": Expect("<i2", (2, n)),
        "points": Expect("<f4", count=n, npy=False, per=4, what="points"),
        "raw_points": Expect("<f4", count=n, npy=False, per=4, what="points"),
        "point_times": Expect("<f4", (n,)),
        "labels": Expect("<u4", count=n, npy=False, what="labels"),
    }[kind]
