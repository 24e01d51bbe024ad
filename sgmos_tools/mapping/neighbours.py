"""Fixed-radius neighbour tests through Open3D's hybrid search (no SciPy needed), in float64, batched."""

from __future__ import annotations

import numpy as np

from ..native_guards import native_array, positive


class RadiusIndex:
    """Answers 'has this query point a reference point within ``radius``?' for many queries at once."""

    def __init__(self, points: np.ndarray, radius: float) -> None:
        import open3d as o3d

        self.radius = positive(radius, "search radius")
        ref_xyz = native_array(
            np.reshape(points, (-1, 3)), "search points", dtype=np.float64, shape=(None, 3), finite=True
        )
        self.size = int(ref_xyz.shape[0])
        self._nns = None
        if self.size:
            ref = o3d.core.Tensor(ref_xyz)
            self._nns = o3d.core.nns.NearestNeighborSearch(ref)
            if not self._nns.hybrid_index(self.radius):
                raise RuntimeError("Open3D could not build a radius index")

    def within(self, queries: np.ndarray, *, batch: int = 1 << 20) -> np.ndarray:
        """(M,) bool: query points with at least one reference point at distance <= radius."""
        import open3d as o3d

        q = native_array(np.reshape(queries, (-1, 3)), "query points", dtype=np.float64, shape=(None, 3), finite=True)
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
