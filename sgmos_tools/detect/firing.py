"""The firing pose of each column of a deskewed scan, recovered from its points as fired and as deskewed.

Deskewing moved every point from its firing frame into the scan's reference frame; within one column of the range
image the points were fired at nearly one instant, so one rigid transform (Kabsch, least squares) carries that
column's points as fired onto the same points deskewed. The visibility test reads a rolling-shutter query as its
sensor fired it (visibility.py): its skewed range image, each column from that transform's pose. Recovering it
from the points works whatever deskewed them (a dataset's poses or KISS-ICP's motion).
"""

from __future__ import annotations

import numpy as np

MIN_POINTS = 3  # a column with fewer points takes the nearest column's pose


def column_frames(fired: np.ndarray, deskewed: np.ndarray, col: np.ndarray, W: int) -> np.ndarray:
    """(W, 4, 4) column frame <- reference frame: the inverse of the rigid transform taking each column's
    ``fired`` points (N, 3) onto their ``deskewed`` twins; ``col`` (N,) each point's column in the image of the
    fired points (-1: none). Columns with under MIN_POINTS points take the nearest such column's (identity when no
    column has enough)."""
    ok = col >= 0
    c = col[ok].astype(np.int64)
    a = np.asarray(fired, dtype=np.float64)[ok, :3]
    b = np.asarray(deskewed, dtype=np.float64)[ok, :3]
    count = np.bincount(c, minlength=W).astype(np.float64)
    out = np.broadcast_to(np.eye(4), (W, 4, 4)).copy()
    good = count >= MIN_POINTS
    if not good.any():
        return out
    n = np.maximum(count, 1.0)[:, None]
    mean_a = np.stack([np.bincount(c, a[:, k], minlength=W) for k in range(3)], axis=1) / n
    mean_b = np.stack([np.bincount(c, b[:, k], minlength=W) for k in range(3)], axis=1) / n
    da, db = a - mean_a[c], b - mean_b[c]
    cov = np.zeros((W, 3, 3))
    for i in range(3):
        for j in range(3):
            cov[:, i, j] = np.bincount(c, da[:, i] * db[:, j], minlength=W)
    u, _, vt = np.linalg.svd(cov[good])
    d = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    fix = np.broadcast_to(np.eye(3), (d.size, 3, 3)).copy()
    fix[:, 2, 2] = np.where(d == 0, 1.0, d)
    R = np.swapaxes(vt, 1, 2) @ fix @ np.swapaxes(u, 1, 2)  # deskewed ~ R fired + t
    t = mean_b[good] - np.einsum("wij,wj->wi", R, mean_a[good])
    # the inverse: column frame <- reference
    out[good, :3, :3] = np.swapaxes(R, 1, 2)
    out[good, :3, 3] = -np.einsum("wji,wj->wi", R, t)
    if not good.all():  # the nearest column with enough points, around the circle
        have = np.flatnonzero(good)
        idx = np.arange(W)
        gap = np.abs(idx[:, None] - have[None, :])
        out = out[have[np.argmin(np.minimum(gap, W - gap), axis=1)]]
    return out
