"""PCD files with their header (FIELDS, VIEWPOINT): what the DynamicMap_Benchmark stores scans and ground truth in.

Open3D reads PCD points but not the VIEWPOINT line, which that benchmark uses for each scan's sensor pose
(``VIEWPOINT tx ty tz qw qx qy qz``, the points already in the world frame). ``ascii`` and ``binary`` data are
read; ``binary_compressed`` is refused with a one-line error. Writes are binary and atomic.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .atomic import atomic_write_bytes
from .ros.messages import matrix_to_quaternion, quaternion_to_matrix

_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("I", 1): "i1"}
_TYPES |= {("I", 2): "i2", ("I", 4): "i4", ("U", 8): "u8", ("I", 8): "i8"}
_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


@dataclass
class PcdCloud:
    """Per-field columns (first element of multi-count fields) and the header's viewpoint as a 4x4 pose."""

    fields: dict[str, np.ndarray]
    viewpoint: np.ndarray  # 4x4 world <- sensor

    @property
    def xyz(self) -> np.ndarray:
        return np.column_stack([self.fields["x"], self.fields["y"], self.fields["z"]]).astype(np.float64)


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
        if key.upper() not in _HEADER_KEYS:
            raise InputError(path, f"not a PCD file (unexpected header line {line[:40]!r})")
        header[key.upper()] = vals
    try:
        names = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(names))]
        n = int(header.get("POINTS", [0])[0]) if "POINTS" in header else int(header["WIDTH"][0])
        vp = [float(v) for v in header.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"])]
        dtype = np.dtype(
            [(f"{nm}", _TYPES[(t.upper(), s)], (c,)) for nm, s, t, c in zip(names, sizes, types, counts, strict=True)]
        )
    except (KeyError, ValueError, IndexError) as e:
        raise InputError(path, f"malformed PCD header ({type(e).__name__}: {e})") from None
    if len(vp) != 7:
        raise InputError(path, f"VIEWPOINT needs 7 values (tx ty tz qw qx qy qz), got {len(vp)}")
    kind = header["DATA"][0].lower()
    if kind == "binary":
        if len(raw) - pos < n * dtype.itemsize:
            raise InputError(path, f"holds {len(raw) - pos} data bytes for {n} points of {dtype.itemsize} bytes")
        arr = np.frombuffer(raw, dtype=dtype, count=n, offset=pos)
    elif kind == "ascii":
        rows = np.loadtxt(raw[pos:].decode("ascii").splitlines(), ndmin=2) if n else np.zeros((0, sum(counts)))
        if rows.shape[0] != n:
            raise InputError(path, f"has {rows.shape[0]} ascii rows for POINTS {n}")
        arr = np.zeros(n, dtype=dtype)
        col = 0
        for nm, c in zip(names, counts, strict=True):
            arr[nm] = rows[:, col : col + c]
            col += c
    else:
        raise InputError(
            path, f"PCD DATA {kind} is not supported (ascii or binary; convert with pcl_convert_pcd_ascii_binary)"
        )
    fields = {nm: np.array(arr[nm][:, 0]) for nm in names}
    for axis in ("x", "y", "z"):
        if axis not in fields:
            raise InputError(path, f"has no {axis} field (FIELDS {' '.join(names)})")
    return PcdCloud(fields, viewpoint_pose(vp))


def write_pcd(path: str | Path, fields: dict[str, np.ndarray], viewpoint: np.ndarray | None = None) -> None:
    """Write columns (float32 / uint / int arrays of one length) as a binary PCD with a VIEWPOINT, atomically."""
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
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT {' '.join(f'{v:.17g}' for v in vp)}\nPOINTS {n}\nDATA binary\n"
    )
    rec = np.zeros(n, dtype=[(k, c.dtype.newbyteorder("<")) for k, c in cols.items()])
    for k, c in cols.items():
        rec[k] = c
    atomic_write_bytes(path, header.encode() + rec.tobytes())
