"""KITTI odometry / SemanticKITTI files: velodyne .bin, .label, poses.txt, calib.txt, times.txt.

Readers check sizes and syntax and raise :class:`InputError` naming the file; writers are atomic.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .atomic import atomic_write_bytes, atomic_write_text

LABEL_MOVING_MIN = 251
LABEL_MOVING_MAX = 259


def read_bin(path: str | Path) -> np.ndarray:
    """A velodyne scan: (N, 4) float32 x, y, z, intensity."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "scan file not found") from None
    except IsADirectoryError:
        raise InputError(path, "expected a .bin file, found a folder") from None
    if len(raw) % 16:
        raise InputError(path, f"size {len(raw)} bytes is not a multiple of 16 (float32 x, y, z, intensity)")
    return np.frombuffer(raw, dtype="<f4").reshape(-1, 4).copy()


def write_bin(path: str | Path, points: np.ndarray) -> None:
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 4:
        raise ValueError(f"points must be (N, 4), got {pts.shape}")
    atomic_write_bytes(path, np.ascontiguousarray(pts, dtype="<f4").tobytes())


def read_label(path: str | Path, expected: int | None = None) -> np.ndarray:
    """A SemanticKITTI label file: (N,) uint32 (semantic = v & 0xFFFF, instance = v >> 16)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "label file not found") from None
    if len(raw) % 4:
        raise InputError(path, f"size {len(raw)} bytes is not a multiple of 4 (uint32 per point)")
    labels = np.frombuffer(raw, dtype="<u4").copy()
    if expected is not None and labels.size != expected:
        raise InputError(path, f"has {labels.size} labels but the scan has {expected} points")
    return labels


def write_label(path: str | Path, labels: np.ndarray) -> None:
    atomic_write_bytes(path, np.ascontiguousarray(labels, dtype="<u4").tobytes())


def split_label(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(semantic, instance) halves of raw labels."""
    lab = np.asarray(labels, dtype=np.uint32)
    return lab & 0xFFFF, lab >> 16


def join_label(semantic: np.ndarray, instance: np.ndarray) -> np.ndarray:
    return (np.asarray(semantic, dtype=np.uint32) & 0xFFFF) | (np.asarray(instance, dtype=np.uint32) << 16)


def read_matrices_3x4(path: str | Path, what: str = "pose") -> np.ndarray:
    """Lines of 12 numbers (3x4 row-major) as (N, 4, 4) float64."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, f"{what} file not found") from None
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise InputError(path, f"line {lineno}: cannot parse numbers: {line[:60]!r}") from None
        if len(values) != 12:
            raise InputError(path, f"line {lineno}: expected 12 numbers (3x4 matrix), found {len(values)}")
        m = np.eye(4)
        m[:3, :4] = np.asarray(values).reshape(3, 4)
        if not np.isfinite(m).all():
            raise InputError(path, f"line {lineno}: non-finite value")
        out.append(m)
    return np.asarray(out, dtype=np.float64).reshape(-1, 4, 4)


def format_matrices_3x4(poses: np.ndarray) -> str:
    """(N, 4, 4) as KITTI text; %.17g keeps float64 exactly so a write-read round trip is lossless."""
    rows = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)[:, :3, :].reshape(-1, 12)
    return "".join(" ".join(f"{v:.17g}" for v in r) + "\n" for r in rows)


def read_poses(path: str | Path) -> np.ndarray:
    """KITTI poses.txt as (N, 4, 4) (in whatever frame the file uses; SemanticKITTI: left camera)."""
    return read_matrices_3x4(path, "poses")


def write_poses(path: str | Path, poses: np.ndarray) -> None:
    atomic_write_text(path, format_matrices_3x4(poses))


def read_calib(path: str | Path) -> dict[str, np.ndarray]:
    """calib.txt as {key: 4x4 matrix} for 12-value entries (P0..P3, Tr), raw arrays otherwise."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, "calibration file not found") from None
    calib: dict[str, np.ndarray] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise InputError(path, f"line {lineno}: expected 'KEY: numbers'")
        try:
            values = np.asarray([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise InputError(path, f"line {lineno}: cannot parse numbers") from None
        if values.size == 12:
            m = np.eye(4)
            m[:3, :4] = values.reshape(3, 4)
            calib[key.strip()] = m
        else:
            calib[key.strip()] = values
    return calib


def write_calib(path: str | Path, calib: dict[str, np.ndarray]) -> None:
    lines = []
    for key, m in calib.items():
        vals = np.asarray(m, dtype=np.float64)
        vals = vals[:3, :4].reshape(-1) if vals.shape == (4, 4) else vals.reshape(-1)
        lines.append(f"{key}: " + " ".join(f"{v:.17g}" for v in vals) + "\n")
    atomic_write_text(path, "".join(lines))


def calib_tr(calib: dict[str, np.ndarray], path: str | Path = "calib.txt") -> np.ndarray:
    """The velodyne -> camera-0 transform Tr (4x4)."""
    tr = calib.get("Tr")
    if tr is None or tr.shape != (4, 4):
        raise InputError(path, "no 'Tr' (velodyne to camera) entry with 12 numbers")
    return tr


def camera_to_lidar(poses_cam: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """SemanticKITTI camera-frame poses to LiDAR-frame poses: inv(Tr) @ T @ Tr."""
    return np.linalg.inv(tr) @ np.asarray(poses_cam) @ tr


def lidar_to_camera(poses_lidar: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """The inverse of :func:`camera_to_lidar`: Tr @ T @ inv(Tr)."""
    return tr @ np.asarray(poses_lidar) @ np.linalg.inv(tr)


def read_times(path: str | Path) -> np.ndarray:
    """times.txt: one time in seconds per line, as float64."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    except FileNotFoundError:
        raise InputError(path, "times file not found") from None
    try:
        return np.asarray([float(ln.split()[0]) for ln in lines], dtype=np.float64)
    except ValueError:
        raise InputError(path, "cannot parse a time (one number in seconds per line)") from None


def write_times(path: str | Path, times: np.ndarray) -> None:
    atomic_write_text(path, "".join(f"{t:.9e}\n" for t in np.asarray(times, dtype=np.float64)))
