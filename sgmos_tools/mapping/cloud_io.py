"""Map files: binary PCD (x, y, z, intensity as float32) or binary PLY, written through Open3D atomically.

Open3D picks the format from the file name, so the temporary file keeps the extension; it is renamed onto the
target only once Open3D reports success, so an interrupted or failed write never leaves a map that looks complete.
Both formats open in Open3D, CloudCompare and PCL. PCD maps are read by io/pcd.py (the package's one PCD reader,
which gives the fields Open3D's would); PLY maps by Open3D, or directly when laid out as build-map writes them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError, InputError
from ..io.atomic import atomic_path
from ..io.pcd import PcdCloud, read_pcd, write_pcd

FORMATS = (".pcd", ".ply")


def check_cloud_path(path: str | Path) -> Path:
    """The output path, refused early when its extension is not one we write."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ConfigError(f"{path}: map files must end in .pcd or .ply")
    return path


def write_cloud(
    path: str | Path,
    xyz: np.ndarray,
    intensity: np.ndarray,
    *,
    extra: dict[str, np.ndarray] | None = None,
    colors: np.ndarray | None = None,
) -> None:
    """Write (N, 3) positions and (N,) intensities as float32 binary PCD/PLY, atomically.

    ``extra``: more per-point fields (PLY properties / PCD fields, e.g. int32 ``scans_seen``, float32
    ``moving_share``); ``colors``: (N, 3) uint8 RGB (PLY red/green/blue, PCD rgb), which viewers show as is.
    """
    import open3d as o3d

    path = check_cloud_path(path)
    xyz = np.ascontiguousarray(xyz, dtype=np.float32).reshape(-1, 3)
    inten = np.ascontiguousarray(intensity, dtype=np.float32).reshape(-1, 1)
    if inten.shape[0] != xyz.shape[0]:
        raise ValueError(f"{xyz.shape[0]} positions but {inten.shape[0]} intensities")
    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor.from_numpy(xyz)  # the arrays outlive the write: no copy needed
    pc.point.intensity = o3d.core.Tensor.from_numpy(inten)
    for name, values in (extra or {}).items():
        col = np.ascontiguousarray(values).reshape(-1, 1)
        if col.shape[0] != xyz.shape[0]:
            raise ValueError(f"{name}: {col.shape[0]} values for {xyz.shape[0]} points")
        pc.point[name] = o3d.core.Tensor.from_numpy(col)
    if colors is not None:
        pc.point.colors = o3d.core.Tensor.from_numpy(np.ascontiguousarray(colors, dtype=np.uint8).reshape(-1, 3))
    with atomic_path(path, suffix=path.suffix) as tmp:
        if xyz.shape[0] == 0:
            _write_empty(tmp)
        elif not o3d.t.io.write_point_cloud(tmp, pc, write_ascii=False, compressed=False, print_progress=False):
            raise InputError(path, "Open3D could not write the map file")


def _write_empty(path: Path) -> None:
    """Open3D refuses to write an empty cloud; a map with no points is still a valid (empty) file."""
    if path.suffix.lower() == ".pcd":
        empty = np.zeros(0, dtype=np.float32)
        write_pcd(path, {"x": empty, "y": empty, "z": empty, "intensity": empty})
        return
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
        "property float z\nproperty float intensity\nend_header\n"
    )
    path.write_text(header)


def read_fields(path: str | Path) -> dict[str, np.ndarray]:
    """Every per-point field of a PCD/PLY map as (N,) or (N, 3) arrays ('positions', 'intensity', 'colors', ...)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "map file not found")
    if path.suffix.lower() == ".pcd":
        return _pcd_fields(read_pcd(path))
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pc = o3d.t.io.read_point_cloud(path)
    out = {}
    for name in pc.point:
        a = pc.point[name].numpy()
        out[name] = a.reshape(-1) if a.ndim == 2 and a.shape[1] == 1 else a
    return out


_GROUPED = ("x", "y", "z", "normal_x", "normal_y", "normal_z", "rgb", "rgba")


def _pcd_fields(pcd: PcdCloud) -> dict[str, np.ndarray]:
    """A PCD's fields named as Open3D names a cloud's: x y z -> positions, normal_x.. -> normals, rgb -> colors
    (uint8), every other field as it is."""
    f = pcd.fields
    out = {"positions": np.column_stack([f["x"], f["y"], f["z"]])}
    if all(k in f for k in ("normal_x", "normal_y", "normal_z")):
        out["normals"] = np.column_stack([f["normal_x"], f["normal_y"], f["normal_z"]])
    colors = pcd.colors
    if colors is not None:
        out["colors"] = colors
    out.update((name, col) for name, col in f.items() if name not in _GROUPED)
    return out


def read_cloud(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 3) float64 positions and (N,) intensities (None when the file has none) of a PCD/PLY map."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "map file not found")
    check_cloud_path(path)
    with path.open("rb") as f:
        head = f.read(400)
    if b"\nPOINTS 0\n" in head or b"\nelement vertex 0\n" in head:
        return np.zeros((0, 3)), np.zeros(0)
    if path.suffix.lower() == ".pcd":
        pcd = read_pcd(path)
        return _finite(path, pcd.xyz), pcd.fields["intensity"].astype(np.float64) if "intensity" in pcd.fields else None
    plain = _plain_ply(path, head)
    if plain is not None:  # the float32 binary PLY that build-map writes: read straight, as Open3D would
        xyz = np.stack([plain["x"], plain["y"], plain["z"]], axis=1).astype(np.float64)
        inten = plain["intensity"].astype(np.float64) if "intensity" in (plain.dtype.names or ()) else None
        return _finite(path, xyz), inten
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pc = o3d.t.io.read_point_cloud(path)
    if "positions" not in pc.point:
        raise InputError(path, "not a readable point cloud (no positions)")
    inten = pc.point.intensity.numpy().reshape(-1).astype(np.float64) if "intensity" in pc.point else None
    return _finite(path, pc.point.positions.numpy().astype(np.float64)), inten


def _finite(path: Path, xyz: np.ndarray) -> np.ndarray:
    """``xyz`` when it is (N, 3) and finite: later searches (Open3D) are undefined on NaN positions, so the file is
    refused here, by name."""
    if xyz.ndim != 2 or xyz.shape[1] != 3 or not np.isfinite(xyz).all():
        raise InputError(path, f"map positions must be finite (N, 3); got {xyz.shape}, some not finite")
    return xyz


def _plain_ply(path: Path, head: bytes) -> np.ndarray | None:
    """The vertices of a binary little-endian PLY whose only element is 'vertex' with float32 properties x, y, z
    (and others), as a structured array; None for any other layout (then Open3D reads it)."""
    end = head.find(b"end_header\n")
    if not head.startswith(b"ply\n") or end < 0:
        return None
    lines = head[:end].decode("ascii", "replace").splitlines()[1:]
    if not lines or lines[0].strip() != "format binary_little_endian 1.0":
        return None
    count, names = -1, []
    for line in lines[1:]:
        w = line.split()
        if not w or w[0] in ("comment", "obj_info"):
            continue
        if w[0] == "element" and len(w) == 3 and w[1] == "vertex" and count < 0 and w[2].isdigit():
            count = int(w[2])
        elif w[0] == "property" and len(w) == 3 and w[1] in ("float", "float32") and count >= 0:
            names.append(w[2])
        else:
            return None
    if count < 0 or not {"x", "y", "z"} <= set(names) or len(set(names)) != len(names):
        return None
    dtype = np.dtype([(n, "<f4") for n in names])
    offset = end + len(b"end_header\n")
    if path.stat().st_size != offset + count * dtype.itemsize:
        return None
    return np.fromfile(path, dtype=dtype, count=count, offset=offset)
