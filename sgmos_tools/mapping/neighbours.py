"""Fixed-radius neighbour tests through Open3D's hybrid search (no SciPy needed), in float64, batched."""

from __future__ import annotations

import numpy as np


class RadiusIndex:
    """Answers 'has this query point a reference point within ``radius``?' for many queries at once."""

    def __init__(self, points: np.ndarray, radius: float) -> None:
        import open3d as o3d

        self.radius = float(radius)
        self.size = int(np.asarray(points).shape[0])
        self._nns = None
        if self.size:
            ref = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3))
            self._nns = o3d.core.nns.NearestNeighborSearch(ref)
            if not self._nns.hybrid_index(self.radius):
                raise RuntimeError("Open3D could not build a radius index")

    def within(self, queries: np.ndarray, *, batch: int = 1 << 20) -> np.ndarray:
        """(M,) bool: query points with at least one reference point at distance <= radius."""
        import open3d as o3d

        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(q.shape[0], dtype=bool)
        if self._nns is None or q.shape[0] == 0:
            return out
        for s in range(0, q.shape[0], batch):
            _, _, counts = self._nns.hybrid_search(o3d.core.Tensor(q[s : s + batch]), self.radius, 1)
            out[s : s + batch] = counts.numpy().reshape(-1) > 0
        return out


def within_radius(reference: np.ndarray, queries: np.ndarray, radius: float) -> np.ndarray:
    """(M,) bool: which ``queries`` have a ``reference`` point within ``radius`` (one-shot convenience)."""
    return RadiusIndex(reference, radius).within(queries)
