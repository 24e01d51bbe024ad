"""Read access to a finished store (:class:`SequenceStore`), memory-mapping its per-scan arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import StoreError
from ..io.kitti import read_bin, read_label
from ..sensors.model import Sensor
from .manifest import read_manifest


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


def open_store(root: str | Path) -> SequenceStore:
    """Open a finished sequence store for reading."""
    return SequenceStore(root)
