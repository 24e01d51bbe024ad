"""Region growing of moving pixels: from FREE-voted seeds over 8-connected pixels of similar range (numba).

Object bottoms and grazing faces rarely get FREE votes (the ground right behind them answers within tau); they
join the object when connected to its seeds, as Dynablox grows clusters from ever-free seeds.
"""

from __future__ import annotations

import numpy as np

from ..mapping.neighbours import within_radius
from ..native.guards import native_array
from ..native.jit import numba


@numba.njit(cache=True, nogil=True)
def grow_kernel(
    ranges: np.ndarray, seeds: np.ndarray, blocked: np.ndarray, tau0: float, rel: float, steps: int
) -> np.ndarray:  # pragma: no cover - compiled
    H, W = ranges.shape
    out = seeds.copy()
    depth = np.full((H, W), -1, dtype=np.int32)
    qr = np.empty(H * W, dtype=np.int32)
    qc = np.empty(H * W, dtype=np.int32)
    head = 0
    tail = 0
    for r in range(H):
        for c in range(W):
            if seeds[r, c] and ranges[r, c] > 0:
                depth[r, c] = 0
                qr[tail] = r
                qc[tail] = c
                tail += 1
    while head < tail:
        r = qr[head]
        c = qc[head]
        head += 1
        d = depth[r, c]
        if steps > 0 and d >= steps:
            continue
        r0 = ranges[r, c]
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= H:
                continue
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                cc = (c + dc) % W
                if out[rr, cc] or blocked[rr, cc]:
                    continue
                r2 = ranges[rr, cc]
                if r2 <= 0 or abs(r2 - r0) > tau0 + rel * r0:
                    continue
                out[rr, cc] = True
                depth[rr, cc] = d + 1
                qr[tail] = rr
                qc[tail] = cc
                tail += 1
    return out


def grow_region(
    ranges: np.ndarray, seeds: np.ndarray, blocked: np.ndarray, *, tau0: float, rel: float, steps: int
) -> np.ndarray:
    """(H, W) bool moving pixels: seeds plus the pixels reachable from them (see module doc)."""
    # the kernel walks the three images with one (H, W): they must have that shape (no bounds checks)
    r = native_array(ranges, "region growing ranges", dtype=np.float32, shape=(None, None))
    return grow_kernel(
        r,
        native_array(seeds, "region growing seeds", dtype=np.bool_, shape=r.shape),
        native_array(blocked, "region growing mask", dtype=np.bool_, shape=r.shape),
        float(tau0),
        float(rel),
        int(steps),
    )


def grow_3d(xyz: np.ndarray, seeds: np.ndarray, open_: np.ndarray, *, radius: float, steps: int) -> np.ndarray:
    """(N,) bool: the ``open_`` points joined to ``seeds`` by chains of at most ``steps`` hops of <= ``radius``
    metres (seeds themselves not included).

    Pixel adjacency cannot cross the rows a sparse beam table leaves between an object's beams, nor reach points
    that lost their pixel to another; a radius in metres does both.
    """
    joined = np.zeros(seeds.shape, dtype=bool)
    frontier = np.asarray(seeds, dtype=bool)
    for _ in range(max(steps, 1)):
        cand = np.flatnonzero(open_ & ~joined & ~seeds)
        if cand.size == 0 or not frontier.any():
            break
        new = cand[within_radius(xyz[frontier], xyz[cand], radius)]
        joined[new] = True
        frontier = np.zeros_like(joined)
        frontier[new] = True
    return joined
