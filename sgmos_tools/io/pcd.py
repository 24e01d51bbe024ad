"""PCD files, the one reader of them: DynamicMap_Benchmark scans and ground truth, and build-map's .pcd maps.

The benchmark keeps each scan's sensor pose in the VIEWPOINT line (``VIEWPOINT tx ty tz qw qx qy qz``, the points
already in the world frame), which Open3D does not read. ``ascii``, ``binary`` and ``binary_compressed`` (LZF,
field by field) data are read; every field keeps its type, a field of COUNT > 1 its first element (as Open3D and
PCL's point types read them), and a packed ``rgb`` / ``rgba`` field unpacks to colours. Malformed files raise
:class:`InputError` naming the file. Writes are binary or ascii, and atomic.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .atomic import atomic_write_bytes
from .ros.messages import matrix_to_quaternion, quaternion_to_matrix

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("I", 1): "i1"}
_TYPES |= {("I", 2): "<i2", ("I", 4): "<i4", ("U", 8): "<u8", ("I", 8): "<i8"}
_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_SYNONYMS = {"COLUMNS": "FIELDS"}  # PCD 0.6 and older name the fields COLUMNS


@dataclass
class PcdCloud:
    """Per-field columns (first element of multi-count fields) and the header's viewpoint as a 4x4 pose."""

    fields: dict[str, np.ndarray]
    viewpoint: np.ndarray  # 4x4 world <- sensor

    @property
    def xyz(self) -> np.ndarray:
        """(N, 3) float64 positions."""
        return np.column_stack([self.fields["x"], self.fields["y"], self.fields["z"]]).astype(np.float64)

    @property
    def colors(self) -> np.ndarray | None:
        """(N, 3) uint8 RGB of a packed ``rgb`` (else ``rgba``) field, None without one.

        PCL packs a colour as the 4 bytes 0xAARRGGBB of a float or an integer field; a packed field of another size
        reads as black, as Open3D reads it.
        """
        for name in ("rgb", "rgba"):
            if name in self.fields:
                packed = np.ascontiguousarray(self.fields[name])
                if packed.dtype.itemsize != 4:
                    return np.zeros((packed.shape[0], 3), dtype=np.uint8)
                return packed.view(np.uint8).reshape(-1, 4)[:, 2::-1].copy()  # little-endian B G R A -> R G B
        return None


def viewpoint_pose(values: list[float]) -> np.ndarray:
    """4x4 pose of a VIEWPOINT ``tx ty tz qw qx qy qz``."""
    tx, ty, tz, qw, qx, qy, qz = values
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(np.array([qx, qy, qz, qw])) if any((qw, qx, qy, qz)) else np.eye(3)
    T[:3, 3] = [tx, ty, tz]
    return T


def read_viewpoint(path: str | Path) -> np.ndarray:
    """The 4x4 sensor pose in a PCD header (identity when it has no VIEWPOINT), reading the header only."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(4096)
    except OSError as e:
        raise InputError(path, f"cannot read: {e.strerror}") from None
    for line in head.split(b"\n"):
        if line.startswith(b"VIEWPOINT"):
            try:
                vals = [float(v) for v in line.split()[1:]]
            except ValueError:
                raise InputError(path, "VIEWPOINT holds a value that is not a number") from None
            if len(vals) != 7:
                raise InputError(path, f"VIEWPOINT needs 7 values (tx ty tz qw qx qy qz), got {len(vals)}")
            return viewpoint_pose(vals)
        if line.startswith(b"DATA"):
            break
    return np.eye(4)


def read_pcd(path: str | Path) -> PcdCloud:
    """Read a PCD file's fields and viewpoint; malformed files raise :class:`InputError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "PCD file not found")
    raw = path.read_bytes()
    header, pos = _read_header(path, raw)
    try:
        names = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(names))]
        if "POINTS" in header:
            n = int(header["POINTS"][0])
        else:
            n = int(header["WIDTH"][0]) * int(header.get("HEIGHT", ["1"])[0])
        vp = [float(v) for v in header.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"])]
        dtype = np.dtype(
            [(f"{nm}", _TYPES[(t.upper(), s)], (c,)) for nm, s, t, c in zip(names, sizes, types, counts, strict=True)]
        )
    except (KeyError, ValueError, IndexError) as e:
        raise InputError(path, f"malformed PCD header ({type(e).__name__}: {e})") from None
    if len(vp) != 7:
        raise InputError(path, f"VIEWPOINT needs 7 values (tx ty tz qw qx qy qz), got {len(vp)}")
    kind = header["DATA"][0].lower() if header["DATA"] else ""
    if kind == "binary":
        if len(raw) - pos < n * dtype.itemsize:
            raise InputError(path, f"holds {len(raw) - pos} data bytes for {n} points of {dtype.itemsize} bytes")
        arr = np.frombuffer(raw, dtype=dtype, count=n, offset=pos)
    elif kind == "binary_compressed":
        arr = _unpack_compressed(path, raw, pos, dtype, n)
    elif kind == "ascii":
        arr = _parse_ascii(path, raw[pos:], dtype, n)
    else:
        raise InputError(path, f"PCD DATA {kind or '(none)'} is not supported (ascii, binary or binary_compressed)")
    fields = {nm: np.array(arr[nm][:, 0]) for nm in names}
    for axis in ("x", "y", "z"):
        if axis not in fields:
            raise InputError(path, f"has no {axis} field (FIELDS {' '.join(names)})")
    return PcdCloud(fields, viewpoint_pose(vp))


def _read_header(path: Path, raw: bytes) -> tuple[dict[str, list[str]], int]:
    """The header's lines up to DATA (key -> values) and where the data begin."""
    header: dict[str, list[str]] = {}
    pos = 0
    while "DATA" not in header:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise InputError(path, "not a PCD file (no DATA line in the header)")
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        key = _SYNONYMS.get(key.upper(), key.upper())
        if key not in _HEADER_KEYS:
            raise InputError(path, f"not a PCD file (unexpected header line {line[:40]!r})")
        header[key] = vals
    return header, pos


def _unpack_compressed(path: Path, raw: bytes, pos: int, dtype: np.dtype, n: int) -> np.ndarray:
    """``binary_compressed`` data: uint32 compressed and unpacked sizes, then LZF of each field's column in turn."""
    from .lzf import lzf_decompress

    if len(raw) - pos < 8:
        raise InputError(path, "binary_compressed data end before their two sizes")
    packed, size = (int(v) for v in np.frombuffer(raw, dtype="<u4", count=2, offset=pos))
    if size != n * dtype.itemsize:
        raise InputError(path, f"binary_compressed data unpack to {size} bytes, not {n} points of {dtype.itemsize}")
    if len(raw) - pos - 8 < packed:
        raise InputError(path, f"holds {len(raw) - pos - 8} of its {packed} compressed data bytes")
    try:
        flat = lzf_decompress(raw[pos + 8 : pos + 8 + packed], size)
    except ValueError as e:
        raise InputError(path, f"binary_compressed data do not unpack ({e})") from None
    arr = np.empty(n, dtype=dtype)
    offset = 0
    for name in dtype.names or ():
        sub = dtype[name]  # (count,) of the field's type; its column holds n of them
        arr[name] = np.frombuffer(flat, dtype=sub.base, count=n * sub.shape[0], offset=offset).reshape(n, -1)
        offset += n * sub.itemsize
    return arr


def _parse_ascii(path: Path, text: bytes, dtype: np.dtype, n: int) -> np.ndarray:
    """``ascii`` data: one line per point, every field's values in turn, each parsed as its own type."""
    rows = [line.split() for line in text.decode("ascii", "replace").splitlines()]
    rows = [r for r in rows if r and not r[0].startswith("#")]
    if len(rows) != n:
        raise InputError(path, f"has {len(rows)} ascii rows for POINTS {n}")
    width = sum(dtype[name].shape[0] for name in dtype.names or ())
    short = next((k for k, r in enumerate(rows) if len(r) != width), None)
    if short is not None:
        raise InputError(path, f"ascii row {short + 1} has {len(rows[short])} values; the header names {width}")
    cells = np.array(rows, dtype=str).reshape(n, width)
    arr = np.zeros(n, dtype=dtype)
    col = 0
    for name in dtype.names or ():
        sub = dtype[name]
        block = cells[:, col : col + sub.shape[0]]
        try:
            try:
                arr[name] = block.astype(sub.base)
            except ValueError:
                if sub.base.kind == "f":
                    raise
                arr[name] = block.astype(np.float64)  # an integer field written as 1.0: truncated, as before
        except ValueError:
            raise InputError(path, f"ascii field {name} holds a value that is not a number") from None
        col += sub.shape[0]
    return arr


def write_pcd(
    path: str | Path, fields: dict[str, np.ndarray], viewpoint: np.ndarray | None = None, *, data: str = "binary"
) -> None:
    """Write columns (float / uint / int arrays of one length) as a PCD with a VIEWPOINT, atomically.

    ``data``: 'binary' (little-endian records) or 'ascii' (floats with enough digits to read back exactly).
    """
    if data not in ("binary", "ascii"):
        raise ValueError(f"write_pcd writes binary or ascii data, not {data!r}")
    cols = {k: np.ascontiguousarray(v).reshape(-1) for k, v in fields.items()}
    n = next(iter(cols.values())).shape[0]
    T = np.eye(4) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
    q = matrix_to_quaternion(T[:3, :3])
    vp = [*T[:3, 3], q[3], q[0], q[1], q[2]]
    letter = {"f": "F", "u": "U", "i": "I"}
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(cols)}\nSIZE {' '.join(str(c.dtype.itemsize) for c in cols.values())}\n"
        f"TYPE {' '.join(letter[c.dtype.kind] for c in cols.values())}\nCOUNT {' '.join('1' for _ in cols)}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT {' '.join(f'{v:.17g}' for v in vp)}\nPOINTS {n}\nDATA {data}\n"
    )
    if data == "ascii":
        # 9 significant digits read back to the same float32, 17 to the same float64
        text = [np.char.mod(_ASCII_FORMAT.get((c.dtype.kind, c.dtype.itemsize), "%d"), c) for c in cols.values()]
        body = "".join(" ".join(row) + "\n" for row in zip(*text, strict=True)).encode()
    else:
        rec = np.zeros(n, dtype=[(k, c.dtype.newbyteorder("<")) for k, c in cols.items()])
        for k, c in cols.items():
            rec[k] = c
        body = rec.tobytes()
    atomic_write_bytes(path, header.encode() + body)


_ASCII_FORMAT = {("f", 4): "%.9g", ("f", 8): "%.17g"}
