"""Writing a store scan by scan (:class:`StoreWriter`): atomic files, the range image last, resumable."""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreError
from ..io.atomic import atomic_save_npy, atomic_write_text
from ..io.kitti import write_bin, write_label, write_poses
from ..io.tum import write_tum
from ..sensors.model import Sensor
from ..version import __version__
from .manifest import MANIFEST, STORE_FORMAT, STORE_VERSION, params_digest, read_manifest
from .reader import SequenceStore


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
