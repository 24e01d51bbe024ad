"""Read access to a finished store (:class:`SequenceStore`), memory-mapping its per-scan arrays.

This is the one door every command reads a store through: each file is checked as it is read (size, the digest
recorded when it was written, the .npy header, dtype and shape against the manifest), and whatever is wrong
becomes a :class:`StoreDamagedError` naming the file, the problem and the command that rebuilds it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import StoreDamagedError, StoreError
from ..io.kitti import read_bin
from ..sensors.model import Sensor
from .files import Expect, Record, load_npy, mmap_npy, preprocess_command, read_checked, read_digests, scan_expect
from .files import scan_file as _scan_file
from .manifest import MANIFEST, manifest_problems, read_manifest


@dataclass(frozen=True)
class StoreScan:
    """Everything a store holds of one scan (``store[i]``), read and checked at once."""

    name: str
    points: np.ndarray  # (N, 4) float32
    range_image: np.ndarray  # (5, H, W) float32
    index: np.ndarray  # (H, W) int32
    row: np.ndarray  # (N,) int32, -1 for points off the image
    col: np.ndarray
    labels: np.ndarray | None  # (N,) uint32 ground truth, None without
    pose: np.ndarray  # (4, 4) float64
    time: float


class SequenceStore:
    """Read access to a finished store: length, range images, points, poses, labels by scan index."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.manifest = read_manifest(self.root)
        if not self.manifest.get("complete"):
            raise StoreError(
                self.root, "store is incomplete (interrupted preprocess); rerun the same command to resume"
            )
        bad = manifest_problems(self.manifest)
        if bad:
            raise StoreDamagedError(
                self.root / MANIFEST, bad[0], preprocess_command(self.root, self.manifest, extra=" --force")
            )
        self.sensor = Sensor.from_dict(self.manifest["sensor"])
        self.names: list[str] = [s["name"] for s in self.manifest["scans"]]
        self._npoints = [int(s["points"]) for s in self.manifest["scans"]]
        ref = self.manifest.get("points_ref")
        self._points_dir = Path(ref) if ref else self.root / "points"
        self._poses: np.ndarray | None = None
        self._times: np.ndarray | None = None
        self._records: dict[str, Record] | None = None
        self._mapped_ok: set[str] = set()  # files whose digest a memory map was checked against once

    @property
    def rebuild(self) -> str:
        """The command that rewrites this store's damaged files (a resumed preprocess)."""
        return preprocess_command(self.root, self.manifest)

    @property
    def records(self) -> dict[str, Record]:
        """Size and digest of each file as written (empty for a store written before digests were recorded)."""
        if self._records is None:
            got = read_digests(self.root)
            self._records = {} if got is None else got[0]
        return self._records

    def _scan_path(self, kind: str, i: int) -> tuple[Path, str]:
        rel = _scan_file(kind, self.names[i])
        return self.root / rel, rel

    def _load(self, kind: str, i: int) -> np.ndarray:
        path, rel = self._scan_path(kind, i)
        expect = scan_expect(kind, self.sensor.H, self.sensor.W, self._npoints[i])
        return load_npy(path, expect, self.records.get(rel), self.rebuild)

    def _raw(self, kind: str, i: int) -> bytes:
        path, rel = self._scan_path(kind, i)
        expect = scan_expect(kind, self.sensor.H, self.sensor.W, self._npoints[i])
        return read_checked(path, expect, self.records.get(rel), self.rebuild)

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, i: int) -> StoreScan:
        """Scan ``i`` whole (:class:`StoreScan`); a damaged or missing file raises StoreDamagedError."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"scan {i} of a store of {len(self)}")
        i %= len(self)
        row, col = self.pixels(i)
        return StoreScan(
            self.names[i],
            self.points(i),
            self.range_image(i),
            self.index_map(i),
            row,
            col,
            self.labels(i),
            self.pose(i),
            float(self.times[i]),
        )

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
            expect = Expect("<f8", (len(self), 4, 4))
            self._poses = load_npy(self.root / "poses.npy", expect, self.records.get("poses.npy"), self.rebuild)
        return self._poses

    @property
    def times(self) -> np.ndarray:
        """(N,) float64 scan times in seconds."""
        if self._times is None:
            expect = Expect("<f8", (len(self),))
            self._times = load_npy(self.root / "times.npy", expect, self.records.get("times.npy"), self.rebuild)
        return self._times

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
        """(5, H, W) float32 range, x, y, z, intensity (range -1 where empty); ``mmap``: a read-only memory map,
        its file's digest checked the first time this store maps it (once per file, not on every map)."""
        if mmap:
            path, rel = self._scan_path("range", i)
            expect = scan_expect("range", self.sensor.H, self.sensor.W, 0)
            if rel not in self._mapped_ok and rel in self.records:
                read_checked(path, expect, self.records[rel], self.rebuild)
                self._mapped_ok.add(rel)
            return mmap_npy(path, expect, self.rebuild)
        return self._load("range", i)

    def index_map(self, i: int) -> np.ndarray:
        """(H, W) int32: which point won each pixel, -1 when empty."""
        return self._load("index", i)

    def pixels(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int32 of every point of scan i, -1 for invalid points. Checked here, once for every kernel
        that indexes an image by them without bounds checks: (2, N) and inside the sensor's image."""
        path = self._file("pixels", i, ".npy")
        rc = self._load("pixels", i).astype(np.int32)
        n = self._npoints[i]
        row, col = rc[0], rc[1]
        on = row >= 0
        if n and on.any():
            H, W = self.sensor.H, self.sensor.W
            if row.min() < -1 or row.max() >= H or col[on].min() < 0 or col[on].max() >= W:
                raise StoreDamagedError(path, f"has pixels outside the {H} x {W} image", self.rebuild)
        return row, col

    def points(self, i: int) -> np.ndarray:
        """(N, 4) float32 points in the scan's original order (degenerate points filtered by preprocess, deskewed
        when the manifest says so)."""
        own = self._file("points", i, ".bin")
        if own.is_file() or self.manifest.get("points_ref") is None:
            return np.frombuffer(self._raw("points", i), dtype="<f4").reshape(-1, 4).copy()
        path = self._points_dir / f"{self.names[i]}.bin"  # the source's own file (KITTI), not the store's
        pts = read_bin(path)
        if pts.shape[0] != self._npoints[i]:
            raise StoreError(path, f"has {pts.shape[0]} points, the store recorded {self._npoints[i]}")
        return pts

    def raw_points(self, i: int) -> np.ndarray:
        """(N, 4) float32 points as the sensor reported them (before deskewing; ``points`` when not deskewed)."""
        path, rel = self._scan_path("raw_points", i)
        if not path.is_file() and rel not in self.records:
            return self.points(i)
        return np.frombuffer(self._raw("raw_points", i), dtype="<f4").reshape(-1, 4).copy()

    def is_deskewed(self, i: int) -> bool:
        """Whether scan i was deskewed (its points as the sensor reported them are kept in ``raw_points``)."""
        path, rel = self._scan_path("raw_points", i)
        return path.is_file() or rel in self.records

    def point_times(self, i: int) -> np.ndarray | None:
        """Per-point times of scan i (seconds relative to its stamp), or None when it has none usable."""
        path = self._file("point_times", i, ".npy")
        if not self.has_point_times or (
            not path.is_file() and _scan_file("point_times", self.names[i]) not in self.records
        ):
            return None
        return self._load("point_times", i)

    def labels(self, i: int) -> np.ndarray | None:
        """Raw SemanticKITTI labels (uint32) of scan i, or None when the source had none."""
        if not self.has_labels:
            return None
        return np.frombuffer(self._raw("labels", i), dtype="<u4").copy()

    @property
    def predictions_dir(self) -> Path:
        return self.root / "predictions"


def open_store(root: str | Path) -> SequenceStore:
    """Open a finished sequence store for reading."""
    return SequenceStore(root)
