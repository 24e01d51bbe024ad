"""Surface normals from a range image: the cross product of neighbouring pixels' offsets (numpy)."""

from __future__ import annotations

import numpy as np


def _neighbour(a: np.ndarray, drow: int, dcol: int) -> np.ndarray:
    """a shifted so that out[r, c] = a[r + drow, c + dcol]; columns wrap (360 degrees), rows pad with NaN."""
    out = np.roll(a, -dcol, axis=-1)
    if drow:
        out = np.roll(out, -drow, axis=-2)
        if drow > 0:
            out[..., -drow:, :] = np.nan
        else:
            out[..., :-drow, :] = np.nan
    return out


def range_image_normals(image: np.ndarray, *, max_jump: float = 0.1, min_jump: float = 0.3) -> np.ndarray:
    """(H, W, 3) float32 unit normals in the scan frame, NaN where no two fitting neighbours exist.

    Neighbours whose range differs from the pixel's by more than ``min_jump + max_jump * r`` belong to another
    surface and are not used; the normal uses the nearer fitting neighbour on each axis.
    """
    rng = np.where(image[0] > 0, image[0], np.nan).astype(np.float64)
    xyz = np.where(image[0] > 0, image[1:4], np.nan).astype(np.float64)
    lim = min_jump + max_jump * rng

    def axis_offset(d_a: tuple[int, int], d_b: tuple[int, int]) -> np.ndarray:
        best = np.full(xyz.shape, np.nan)
        best_gap = np.full(rng.shape, np.inf)
        for d in (d_a, d_b):
            gap = np.abs(_neighbour(rng, *d) - rng)
            ok = gap <= lim
            off = _neighbour(xyz, *d) - xyz
            if d == d_b:
                off = -off  # keep a consistent orientation along the axis
            take = ok & (gap < best_gap)
            best[:, take] = off[:, take]
            best_gap = np.where(take, gap, best_gap)
        return best

    du = axis_offset((0, 1), (0, -1))
    dv = axis_offset((1, 0), (-1, 0))
    n = np.cross(du, dv, axis=0)
    norm = np.linalg.norm(n, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    n[:, ~(norm > 1e-9)] = np.nan
    return np.moveaxis(n, 0, -1).astype(np.float32)
