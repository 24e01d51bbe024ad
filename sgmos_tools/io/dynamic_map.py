"""A scene of the KTH DynamicMap_Benchmark as a scan source: ``SCENE/pcd/NNNNNN.pcd`` (+ ``SCENE/gt_cloud.pcd``).

Layout (KTH-RPL/DynamicMap_Benchmark, docs/data): every scan is a PCD whose points are already in the world frame
and whose ``VIEWPOINT tx ty tz qw qx qy qz`` is the sensor pose; ``gt_cloud.pcd`` is the ground-truth map with
``intensity`` 1 for dynamic and 0 for static points. The source moves each scan back into its sensor frame (the
store and the range-image projection work there) and serves the viewpoints as the dataset's poses, so the store's
world frame is the benchmark's and the map `build-map` writes lines up with ``gt_cloud.pcd``. The scans carry no
per-point labels; scan times are 0.1 s apart (the format has none).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import invert, transform_points
from .pcd import read_pcd, read_viewpoint
from .source import Scan

SCAN_PERIOD = 0.1


def is_scene(path: Path) -> bool:
    """A folder with a ``pcd/`` sub-folder of .pcd scans."""
    return (path / "pcd").is_dir() and any((path / "pcd").glob("*.pcd"))


class DynamicMapScene:
    """The scans of one DynamicMap_Benchmark scene, in file-name order."""

    kind = "dynamic-map"

    def __init__(self, path: str | Path, *, frames: slice | None = None) -> None:
        self.path = Path(path)
        files = sorted((self.path / "pcd").glob("*.pcd"))
        if frames is not None:
            files = files[frames]
        if not files:
            raise InputError(self.path / "pcd", "no .pcd scans found")
        self.files = files
        self.names = [f.stem for f in files]
        self.gt_cloud = self.path / "gt_cloud.pcd"

    def __len__(self) -> int:
        return len(self.files)

    @property
    def sequence(self) -> str:
        return self.path.name

    @property
    def has_labels(self) -> bool:
        return False

    @property
    def points_ref(self) -> str | None:
        return None

    def __iter__(self) -> Iterator[Scan]:
        for i, f in enumerate(self.files):
            pcd = read_pcd(f)
            world = pcd.xyz
            ok = np.isfinite(world).all(axis=1)
            local = transform_points(invert(pcd.viewpoint), world[ok])
            inten = pcd.fields.get("intensity", np.zeros(world.shape[0]))[ok]
            pts = np.column_stack([local, inten]).astype(np.float32)
            yield Scan(name=self.names[i], points=pts, stamp=i * SCAN_PERIOD)

    def dataset_poses(self) -> np.ndarray | None:
        """The scans' VIEWPOINT poses (world <- sensor) in the benchmark's world frame."""
        return np.stack([read_viewpoint(f) for f in self.files])

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "path": str(self.path.resolve()),
            "sequence": self.sequence,
            "scans": len(self),
            "first": self.names[0],
            "last": self.names[-1],
            "gt_cloud": str(self.gt_cloud.resolve()) if self.gt_cloud.is_file() else None,
        }
