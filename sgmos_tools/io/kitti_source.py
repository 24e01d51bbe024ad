"""A KITTI odometry / SemanticKITTI sequence folder as a :class:`ScanSource`."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .kitti import calib_tr, camera_to_lidar, read_bin, read_calib, read_label, read_poses, read_times
from .source import Scan


class KittiSequence:
    """``sequences/NN`` with velodyne/*.bin and optional labels/, poses.txt, calib.txt, times.txt."""

    kind = "kitti"

    def __init__(self, path: str | Path, *, frames: slice | None = None) -> None:
        self.path = Path(path)
        vel = self.path / "velodyne"
        if not self.path.is_dir():
            raise InputError(self.path, "sequence folder not found")
        if not vel.is_dir():
            raise InputError(self.path, "not a KITTI sequence folder (no velodyne/ inside)")
        files = sorted(vel.glob("*.bin"))
        if frames is not None:
            files = files[frames]
        if not files:
            raise InputError(vel, "no .bin scans found")
        self.files = files
        self.names = [f.stem for f in files]
        label_dir = self.path / "labels"
        self._label_files = [label_dir / f"{n}.label" for n in self.names]
        # Ground truth counts only when every scan has it (SemanticKITTI test sequences have none).
        self._has_labels = label_dir.is_dir() and all(f.is_file() for f in self._label_files)
        self._frames = frames
        self._check_sizes()

    def _check_sizes(self) -> None:
        """Catch truncated scans and label files of the wrong length before anything is written."""
        for i, f in enumerate(self.files):
            size = f.stat().st_size
            if size % 16:
                raise InputError(f, f"size {size} bytes is not a multiple of 16 (float32 x, y, z, intensity)")
            if self._has_labels:
                lsize = self._label_files[i].stat().st_size
                if lsize != size // 4:
                    raise InputError(
                        self._label_files[i], f"has {lsize / 4:g} labels but the scan has {size // 16} points"
                    )

    def __len__(self) -> int:
        return len(self.files)

    @property
    def sequence(self) -> str:
        return self.path.name

    @property
    def has_labels(self) -> bool:
        return self._has_labels

    @property
    def points_ref(self) -> str | None:
        return str((self.path / "velodyne").resolve())

    def times(self) -> np.ndarray:
        tf = self.path / "times.txt"
        if tf.is_file():
            t = read_times(tf)
            t = t[self._frames] if self._frames is not None else t
            if t.size < len(self):
                raise InputError(tf, f"has {t.size} times for {len(self)} scans")
            return t[: len(self)]
        return np.arange(len(self), dtype=np.float64) * 0.1

    def __iter__(self) -> Iterator[Scan]:
        times = self.times()
        for i, f in enumerate(self.files):
            pts = read_bin(f)
            labels = read_label(self._label_files[i], expected=pts.shape[0]) if self._has_labels else None
            yield Scan(name=self.names[i], points=pts, stamp=float(times[i]), labels=labels)

    def dataset_poses(self) -> np.ndarray | None:
        """poses.txt converted from the left-camera frame to the LiDAR frame with calib.txt's Tr."""
        pf, cf = self.path / "poses.txt", self.path / "calib.txt"
        if not pf.is_file():
            return None
        poses = read_poses(pf)
        if self._frames is not None:
            poses = poses[self._frames]
        if poses.shape[0] < len(self):
            raise InputError(pf, f"has {poses.shape[0]} poses for {len(self)} scans")
        if not cf.is_file():
            raise InputError(cf, "poses.txt needs calib.txt (Tr) to convert camera-frame poses to the LiDAR frame")
        tr = calib_tr(read_calib(cf), cf)
        return camera_to_lidar(poses[: len(self)], tr)

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "path": str(self.path.resolve()),
            "sequence": self.sequence,
            "scans": len(self),
            "first": self.names[0],
            "last": self.names[-1],
        }


def sequences_root(path: Path) -> Path:
    """The folder holding a dataset root's sequence folders (``sequences/`` or the path itself)."""
    return path / "sequences" if (path / "sequences").is_dir() else path


def available_sequences(path: Path) -> list[Path]:
    """Every sequence folder (with velodyne/) of a sequence folder or dataset root, sorted by name."""
    if (path / "velodyne").is_dir():
        return [path]
    root = sequences_root(path)
    return sorted(p for p in root.iterdir() if (p / "velodyne").is_dir()) if root.is_dir() else []


def resolve_kitti(path: Path, sequences: list[str] | None) -> list[Path]:
    """Sequence folders for a path that is a sequence folder or a dataset root (``sequences/NN``)."""
    if (path / "velodyne").is_dir():
        if sequences:
            raise InputError(path, "is a single sequence folder; --sequence applies to a dataset root")
        return [path]
    seq_root = sequences_root(path)
    available = [p.name for p in available_sequences(path)]
    if not available:
        raise InputError(path, "no KITTI sequence found (expected velodyne/ or sequences/NN/velodyne/)")
    if sequences == ["all"]:  # every sequence of the root (a dataset-scale run)
        return [seq_root / name for name in available]
    if not sequences:
        if len(available) == 1:
            return [seq_root / available[0]]
        raise InputError(path, f"holds sequences {', '.join(available)}: choose with --sequence NN (repeatable)")
    out = []
    for s in sequences:
        name = s if s in available else s.zfill(2)
        if name not in available:
            raise InputError(seq_root, f"has no sequence {s!r} (found {', '.join(available)})")
        out.append(seq_root / name)
    return out
