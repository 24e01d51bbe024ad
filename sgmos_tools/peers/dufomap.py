"""DUFOMap (Duberg et al., RA-L 2024; pip ``dufomap``) on our points and poses: integrate a sequence, label scans.

DUFOMap marks a voxel void when some scan saw it free (its rays, eroded by d_p for pose error, stopped d_s before
each hit); a point is moving iff its voxel was ever void. It needs every scan before it can label any, so a
labeller integrates the whole sequence first (`integrate`, then `finish`), then labels scans (`moving`).
Defaults are the paper's settings: 0.1 m voxels, d_s 0.2 m, d_p 2, points 0.2-50 m integrated (its main.py),
propagation on, clustering off. The package is an optional extra (``pip install "sgmos-tools[peers]"``).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields
from types import ModuleType
from typing import Any

import numpy as np

from ..errors import ConfigError, MissingExtraError
from ..geometry import transform_points

EXTRA = "peers"


def load_dufomap() -> ModuleType:
    """The ``dufomap`` package, imported quietly (its C++ logs its settings at INFO level unless told otherwise);
    MissingExtraError names the extra that installs it."""
    os.environ.setdefault("GLOG_minloglevel", "1")  # read by the bindings' glog when they load
    try:
        import dufomap
    except ImportError:
        raise MissingExtraError("--method dufomap", EXTRA) from None
    return dufomap


def dufomap_version() -> str:
    """The installed dufomap package's version (recorded with its predictions)."""
    return str(getattr(load_dufomap(), "__version__", "unknown"))


@dataclass(frozen=True)
class DufomapParams:
    """DUFOMap's settings (paper defaults) and the range window of the points it integrates."""

    resolution: float = 0.1  # voxel edge, metres
    d_s: float = 0.2  # hit band: the last d_s metres of every ray are never carved (sensor noise)
    d_p: int = 2  # void only where all voxels within d_p are free in that scan (pose error)
    min_range: float = 0.2  # integrate points with min_range < r < max_range (metres, sensor frame)
    max_range: float = 50.0
    propagate: bool = True  # oncePropagateCluster(if_propagate=...)
    cluster: bool = False  # oncePropagateCluster(if_cluster=...)
    hit_extension: bool = True
    ray_passthrough_hits: bool = False

    @classmethod
    def from_kwargs(cls, **kw: Any) -> DufomapParams:
        """Defaults overridden by ``kw``; unknown names and impossible values are ConfigError."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(kw) - set(known))
        if unknown:
            raise ConfigError(f"unknown DUFOMap parameter(s) {', '.join(unknown)}; known: {', '.join(known)}")
        p = cls(**kw)
        if not p.resolution > 0 or p.d_s < 0 or int(p.d_p) != p.d_p or p.d_p < 0:
            raise ConfigError(f"DUFOMap needs resolution > 0, d_s >= 0 and a whole d_p >= 0, got {p}")
        if not 0 <= p.min_range < p.max_range:
            raise ConfigError(f"DUFOMap's range window needs 0 <= min_range < max_range, got {p}")
        return p

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class DufomapLabeller:
    """One DUFOMap over one sequence: `integrate` every scan, `finish` once, then `moving` for any scan.

    Points are (N, 3) in the scan's sensor frame (deskewed, as a store holds them) and ``pose`` the 4x4
    sensor-to-world transform; the labeller moves them into the world frame itself, so DUFOMap's rays start at
    the pose's origin. ``threads`` 0: DUFOMap's own choice (every core).
    """

    def __init__(self, params: DufomapParams | None = None, *, threads: int = 0) -> None:
        if threads < 0:
            raise ConfigError(f"threads must be 0 (every core) or positive, got {threads}")
        self.params = params or DufomapParams()
        p = self.params
        self._map = load_dufomap().dufomap(
            p.resolution, p.d_s, int(p.d_p), num_threads=threads, hit_extension=p.hit_extension,
            ray_passthrough_hits=p.ray_passthrough_hits,
        )  # fmt: skip
        self.scans = 0
        self.finished = False

    def integrate(self, xyz: np.ndarray, pose: np.ndarray) -> int:
        """Cast one scan's rays (its points inside the range window); returns how many points were cast."""
        if self.finished:
            raise RuntimeError("DufomapLabeller: integrate after finish")
        xyz = np.asarray(xyz, dtype=np.float64)[:, :3]
        r = np.linalg.norm(xyz, axis=1)
        keep = np.isfinite(xyz).all(axis=1) & (r > self.params.min_range) & (r < self.params.max_range)
        T = np.asarray(pose, dtype=np.float64)
        self._map.run(transform_points(T, xyz[keep]), T, cloud_transform=False)
        self.scans += 1
        return int(np.count_nonzero(keep))

    def finish(self) -> None:
        """After the last scan: propagate (and cluster) as configured; labelling may begin."""
        if not self.finished:
            self._map.oncePropagateCluster(if_propagate=self.params.propagate, if_cluster=self.params.cluster)
            self.finished = True

    def moving(self, xyz: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(N,) bool: which points of a scan lie in a voxel DUFOMap saw void (every point, any range; points
        that are not finite are static)."""
        if not self.finished:
            raise RuntimeError("DufomapLabeller: finish before labelling")
        xyz = np.asarray(xyz, dtype=np.float64)[:, :3]
        ok = np.isfinite(xyz).all(axis=1)
        out = np.zeros(xyz.shape[0], dtype=bool)
        if ok.any():
            T = np.asarray(pose, dtype=np.float64)
            out[ok] = np.asarray(self._map.segment(transform_points(T, xyz[ok]), T, cloud_transform=False)) == 1
        return out
