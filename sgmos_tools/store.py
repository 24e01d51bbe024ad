"""The sequence store: one folder per sequence holding everything later commands need.

Layout (format version 1)::

    STORE/manifest.json          format, version, sensor, source, parameters, poses source, per-scan sizes
    STORE/range/NNNNNN.npy       (5, H, W) float32 range image (range, x, y, z, intensity; empty: range -1)
    STORE/index/NNNNNN.npy       (H, W) int32 pixel -> point index (-1 empty)
    STORE/pixels/NNNNNN.npy      (2, N) int16 row and column of every point (-1: invalid point)
    STORE/points/NNNNNN.bin      raw points (KITTI .bin layout), unless the manifest references KITTI files
                                 (then only the scans preprocess filtered, which take precedence)
    STORE/point_times/NNNNNN.npy per-point time in seconds relative to the scan stamp (when the source has it
                                 and they are usable: none for a scan whose times were dropped)
    STORE/raw_points/NNNNNN.bin  the points before deskewing, when preprocess deskewed them (points/ is deskewed)
    STORE/labels/NNNNNN.label    ground truth (SemanticKITTI raw uint32), when the source has it
    STORE/poses.npy, poses.txt   (N, 4, 4) LiDAR-frame poses, and the same in KITTI text form
    STORE/poses.tum              the same poses with the scan times in TUM format (for evo)
    STORE/times.npy              (N,) scan times in seconds
    STORE/predictions/           written by `segment` (NNNNNN.label, 9 static / 251 moving)
    STORE/residuals/NNNNNN.npy   (N, H, W) float32 LMNet residual images, by `preprocess --residuals N`
                                 (residual_cache.py; the manifest's ``residuals`` entry says N and when they apply)

Per-scan .npy files are written atomically and memory-map on read, which gives training random access to any
scan at no parsing cost, lets a resumed run see exactly which scans are complete (the range image is written last),
and keeps the format readable with nothing but numpy.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import StoreError
from .io.atomic import atomic_save_npy, atomic_write_text
from .io.kitti import read_bin, read_label, write_bin, write_label, write_poses
from .io.tum import write_tum
from .sensors import Sensor

STORE_FORMAT = "sgmos-store"
STORE_VERSION = 1
MANIFEST = "manifest.json"


def scan_name(i: int) -> str:
    return f"{i:06d}"


def params_digest(params: dict[str, Any]) -> str:
    """A stable hash of the parameters that decide a store's content."""
    return hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:16]


def read_manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    if not path.is_file():
        raise StoreError(root, "not a sequence store (no manifest.json); run `sgmos-tools preprocess` first")
    try:
        m = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise StoreError(path, f"corrupt manifest: {e}") from None
    if not isinstance(m, dict) or m.get("format") != STORE_FORMAT:
        raise StoreError(path, "not a sgmos-tools store manifest")
    if m.get("version") != STORE_VERSION:
        raise StoreError(path, f"store format version {m.get('version')} is not supported (this is {STORE_VERSION})")
    return m


class SequenceStore:
    """Read access to a finished store: length, range images, points, poses, labels by scan index."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.manifest = read_manifest(self.root)
        if not self.manifest.get("complete"):
            raise StoreError(
                self.root, "store is incomplete (interrupted preprocess); rerun the same command to resume"
            )
        self.sensor = Sensor.from_dict(self.manifest["sensor"])
        self.names: list[str] = [s["name"] for s in self.manifest["scans"]]
        self._npoints = [int(s["points"]) for s in self.manifest["scans"]]
        ref = self.manifest.get("points_ref")
        self._points_dir = Path(ref) if ref else self.root / "points"
        self._poses: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"SequenceStore({str(self.root)!r}, scans={len(self)}, sensor={self.sensor.name!r})"

    @property
    def has_labels(self) -> bool:
        return bool(self.manifest.get("has_labels"))

    @property
    def has_point_times(self) -> bool:
        return bool(self.manifest.get("has_point_times"))

    @property
    def poses(self) -> np.ndarray:
        """(N, 4, 4) float64 LiDAR-frame poses (world <- scan)."""
        if self._poses is None:
            self._poses = np.load(self.root / "poses.npy")
        return self._poses

    @property
    def times(self) -> np.ndarray:
        return np.load(self.root / "times.npy")

    @property
    def stats(self) -> dict[str, list[float]] | None:
        """Per-channel means and stds of the valid pixels of this sequence (for other sensors' normalisation)."""
        return self.manifest.get("stats")

    def num_points(self, i: int) -> int:
        return self._npoints[i]

    def pose(self, i: int) -> np.ndarray:
        return self.poses[i]

    def _file(self, sub: str, i: int, ext: str) -> Path:
        return self.root / sub / f"{self.names[i]}{ext}"

    def range_image(self, i: int, *, mmap: bool = False) -> np.ndarray:
        """(5, H, W) float32 range, x, y, z, intensity (range -1 where empty)."""
        return np.load(self._file("range", i, ".npy"), mmap_mode="r" if mmap else None)

    def index_map(self, i: int) -> np.ndarray:
        """(H, W) int32: which point won each pixel, -1 when empty."""
        return np.load(self._file("index", i, ".npy"))

    def pixels(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int32 of every point of scan i, -1 for invalid points. Checked here, once for every kernel
        that indexes an image by them without bounds checks: (2, N) and inside the sensor's image."""
        path = self._file("pixels", i, ".npy")
        rc = np.load(path).astype(np.int32)
        n = self._npoints[i]
        if rc.shape != (2, n):
            raise StoreError(path, f"has pixels of shape {rc.shape}, expected (2, {n})")
        row, col = rc[0], rc[1]
        on = row >= 0
        if n and on.any():
            H, W = self.sensor.H, self.sensor.W
            if row.min() < -1 or row.max() >= H or col[on].min() < 0 or col[on].max() >= W:
                raise StoreError(path, f"has pixels outside the {H} x {W} image")
        return row, col

    def points(self, i: int) -> np.ndarray:
        """(N, 4) float32 points in the scan's original order (degenerate points filtered by preprocess, deskewed
        when the manifest says so)."""
        own = self._file("points", i, ".bin")
        path = own if own.is_file() else self._points_dir / f"{self.names[i]}.bin"
        pts = read_bin(path)
        if pts.shape[0] != self._npoints[i]:
            raise StoreError(path, f"has {pts.shape[0]} points, the store recorded {self._npoints[i]}")
        return pts

    def raw_points(self, i: int) -> np.ndarray:
        """(N, 4) float32 points as the sensor reported them (before deskewing; ``points`` when not deskewed)."""
        path = self.root / "raw_points" / f"{self.names[i]}.bin"
        return read_bin(path) if path.is_file() else self.points(i)

    def point_times(self, i: int) -> np.ndarray | None:
        """Per-point times of scan i (seconds relative to its stamp), or None when it has none usable."""
        path = self._file("point_times", i, ".npy")
        if not self.has_point_times or not path.is_file():
            return None
        return np.load(path)

    def labels(self, i: int) -> np.ndarray | None:
        """Raw SemanticKITTI labels (uint32) of scan i, or None when the source had none."""
        if not self.has_labels:
            return None
        return read_label(self._file("labels", i, ".label"), expected=self._npoints[i])

    @property
    def predictions_dir(self) -> Path:
        return self.root / "predictions"


def update_manifest(root: str | Path, **keys: Any) -> None:
    """Set top-level keys of a store's manifest (atomically), e.g. the residual cache entry of a later pass."""
    m = read_manifest(Path(root))
    m.update(keys)
    atomic_write_text(Path(root) / MANIFEST, json.dumps(m, indent=1, default=str) + "\n")


def open_store(root: str | Path) -> SequenceStore:
    """Open a finished sequence store for reading."""
    return SequenceStore(root)


@dataclass
class ScanRecord:
    name: str
    points: int


class StoreWriter:
    """Writes a store scan by scan; refuses a store made with other parameters unless ``force``; resumes."""

    def __init__(
        self,
        root: str | Path,
        *,
        sensor: Sensor,
        params: dict[str, Any],
        force: bool = False,
        points_ref: str | None = None,
    ) -> None:
        self.root = Path(root)
        self.sensor = sensor
        self.params = {"sensor": sensor.to_dict(), **params}
        self.digest = params_digest(self.params)
        self.points_ref = points_ref
        self.resumed = False
        self._carry: dict[str, Any] = {}  # manifest entries of later passes that a resumed run keeps
        self._prepare(force)

    def _prepare(self, force: bool) -> None:
        root = self.root
        if root.exists() and not root.is_dir():
            raise StoreError(root, "output exists and is not a folder")
        if (root / MANIFEST).exists():
            try:
                old = read_manifest(root)
                same = old.get("params_digest") == self.digest
                why = "was written with other parameters"
            except StoreError as e:
                same, why = False, str(e).split(": ", 1)[-1]
            if not same:
                if not force:
                    raise StoreError(root, f"existing store {why}; use --force to overwrite it")
                self._wipe()
            else:
                self.resumed = True
                self._carry = {k: old[k] for k in ("residuals",) if k in old}
        elif root.is_dir() and any(root.iterdir()) and not force:
            raise StoreError(root, "output folder is not empty and holds no store; use --force or another --out")
        elif force and root.is_dir():
            self._wipe()
        root.mkdir(parents=True, exist_ok=True)
        self._write_manifest({"complete": False})

    def _wipe(self) -> None:
        for sub in ("range", "index", "pixels", "points", "raw_points", "labels", "point_times", "predictions",
                    "residuals"):  # fmt: skip
            shutil.rmtree(self.root / sub, ignore_errors=True)
        for f in ("poses.npy", "poses.txt", "poses.tum", "times.npy", MANIFEST):
            (self.root / f).unlink(missing_ok=True)

    def _write_manifest(self, extra: dict[str, Any]) -> None:
        from . import __version__

        m = {
            "format": STORE_FORMAT,
            "version": STORE_VERSION,
            "tool_version": __version__,
            "params_digest": self.digest,
            "sensor": self.sensor.to_dict(),
            "params": self.params,
            "points_ref": self.points_ref,
            **self._carry,
            **extra,
        }
        atomic_write_text(self.root / MANIFEST, json.dumps(m, indent=1, default=str) + "\n")

    def is_done(self, name: str) -> bool:
        """A scan is complete once its range image exists (it is written last)."""
        return (self.root / "range" / f"{name}.npy").is_file()

    def range_image(self, name: str) -> np.ndarray:
        """The range image of a completed scan (for statistics on a resumed run)."""
        return np.load(self.root / "range" / f"{name}.npy")

    def write_scan(
        self,
        name: str,
        *,
        points: np.ndarray,
        image: np.ndarray,
        index: np.ndarray,
        row: np.ndarray,
        col: np.ndarray,
        labels: np.ndarray | None = None,
        point_times: np.ndarray | None = None,
        copy_points: bool = False,
        raw_points: np.ndarray | None = None,
    ) -> None:
        """Write one scan's files; the range image goes last so its presence marks completion.

        ``copy_points`` writes the points even into a store that references KITTI files (a filtered scan);
        ``raw_points``: the points as the sensor reported them when ``points`` were deskewed (kept apart).
        """
        if self.points_ref is None or copy_points:
            write_bin(self.root / "points" / f"{name}.bin", points)
        if raw_points is not None:
            write_bin(self.root / "raw_points" / f"{name}.bin", raw_points)
        if labels is not None:
            write_label(self.root / "labels" / f"{name}.label", labels)
        if point_times is not None:
            atomic_save_npy(self.root / "point_times" / f"{name}.npy", np.asarray(point_times, dtype=np.float32))
        atomic_save_npy(self.root / "pixels" / f"{name}.npy", np.stack([row, col]).astype(np.int16))
        atomic_save_npy(self.root / "index" / f"{name}.npy", index.astype(np.int32))
        atomic_save_npy(self.root / "range" / f"{name}.npy", image.astype(np.float32))

    def finalize(
        self,
        scans: list[ScanRecord],
        *,
        poses: np.ndarray,
        times: np.ndarray,
        poses_source: str,
        has_labels: bool,
        has_point_times: bool,
        stats: dict[str, list[float]] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> SequenceStore:
        """Write poses, times and the complete manifest; returns the store opened for reading."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (len(scans), 4, 4):
            raise StoreError(self.root, f"got {poses.shape[0]} poses for {len(scans)} scans")
        atomic_save_npy(self.root / "poses.npy", poses)
        write_poses(self.root / "poses.txt", poses)
        write_tum(self.root / "poses.tum", times, poses)
        atomic_save_npy(self.root / "times.npy", np.asarray(times, dtype=np.float64))
        self._write_manifest(
            {
                "complete": True,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "poses_source": poses_source,
                "has_labels": has_labels,
                "has_point_times": has_point_times,
                "stats": stats,
                "scans": [{"name": s.name, "points": s.points} for s in scans],
                **(extra or {}),
            }
        )
        return SequenceStore(self.root)
