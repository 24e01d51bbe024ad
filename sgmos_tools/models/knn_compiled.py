"""The kNN vote of `knn.knn_vote` compiled for the CPU (numba): the same per-point rule without the (N, S * S)
torch tensors and k argmin passes, for `segment --model` on a CPU where the vote weighs as much as the model.

A point whose whole window holds one class takes that class (at least 1) without the selection: the centre entry
(distance 0) is always among the k smallest and within the cutoff, and every vote goes to that class.
Tested equal to the torch form (tests/test_knn.py); the float32 steps are those of the torch form (range minus
point range, absolute value, times the float32 window weight), so the distances and hence the votes are the same.
"""

from __future__ import annotations

import numpy as np
import torch

from ..native.jit import numba
from .knn import gaussian_window


@numba.njit(cache=True, nogil=True)
def _pixel_classes(probs: np.ndarray, n_classes: int) -> np.ndarray:  # pragma: no cover - compiled
    """(H, W) class of every pixel: argmax over the probabilities (first maximum; a NaN wins, as in torch),
    clamped to the vote's classes. Once per pixel, not once per point and window entry (25 times as many)."""
    C, H, W = probs.shape
    out = np.empty((H, W), dtype=np.int64)
    for rr in range(H):
        for cc in range(W):
            best = probs[0, rr, cc]
            cl = 0
            if not np.isnan(best):
                for q in range(1, C):
                    p = probs[q, rr, cc]
                    if np.isnan(p):
                        cl = q
                        break
                    if p > best:
                        best, cl = p, q
            out[rr, cc] = min(max(cl, 0), n_classes - 1)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _distance(
    rng: np.ndarray, r0: int, c0: int, a: int, b: int, j: int, centre: int, pr: float, weight: np.ndarray
) -> float:  # pragma: no cover - compiled
    """The weighted range distance of window entry j = (a, b) of the padded image at (r0, c0), in the torch
    form's float32 steps; the centre entry is the point itself (distance 0)."""
    v = pr if j == centre else rng[r0 + a, c0 + b]
    return np.float32(abs(np.float32(v - pr))) * weight[j]


@numba.njit(cache=True, nogil=True, inline="always")
def _one_class(pixel_cls: np.ndarray, r0: int, c0: int, size: int) -> bool:  # pragma: no cover - compiled
    """Whether the whole window of the padded class image at (r0, c0) holds one class."""
    first = pixel_cls[r0, c0]
    same = True
    for a in range(size):
        for b in range(size):
            same &= pixel_cls[r0 + a, c0 + b] == first
    return same


@numba.njit(cache=True, nogil=True)
def _vote_kernel(
    rng: np.ndarray,
    pixel_cls: np.ndarray,
    point_range: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
    weight: np.ndarray,
    k: int,
    half: int,
    cutoff: float,
    n_classes: int,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """rng and pixel_cls padded by `_padded` (half rows of +inf / class 0 above and below, half wrapped columns
    each side), so the window of pixel (r, c) is [r, r + size) x [c, c + size) with no test or wrap."""
    size = 2 * half + 1
    ss = size * size
    centre = ss // 2
    cut = np.float32(cutoff)
    dist = np.empty(ss, dtype=np.float32)
    cls = np.empty(ss, dtype=np.int64)
    taken = np.empty(ss, dtype=np.bool_)
    counts = np.empty(n_classes, dtype=np.float32)
    best_d = np.empty(k, dtype=np.float32)
    best_j = np.empty(k, dtype=np.int64)
    for i in range(row.shape[0]):
        r0, c0 = row[i], col[i]
        if r0 < 0:
            out[i] = 1
            continue
        pr = point_range[i]
        if np.isfinite(pr) and _one_class(pixel_cls, r0, c0, size):
            # every window pixel has the centre's class: the centre entry (distance 0, always among the k
            # smallest, within any cutoff) votes for it and so does every other vote; class 0 never wins
            out[i] = max(pixel_cls[r0 + half, c0 + half], 1)
            continue
        for q in range(n_classes):
            counts[q] = 0.0
        if np.isfinite(pr):
            # the k smallest by (distance, window index), kept sorted while the window is read in index order:
            # the same set as k argmin passes (no distance is NaN when the point's range is finite); read in the
            # loop that sorts, which no vectoriser takes, so this mostly scalar kernel carries no wide registers
            n = 0
            j = 0
            for a in range(size):
                for b in range(size):
                    d = _distance(rng, r0, c0, a, b, j, centre, pr, weight)
                    if n < k or d < best_d[k - 1]:
                        p = n if n < k else k - 1
                        while p > 0 and d < best_d[p - 1]:
                            best_d[p], best_j[p] = best_d[p - 1], best_j[p - 1]
                            p -= 1
                        best_d[p], best_j[p] = d, j
                        if n < k:
                            n += 1
                    j += 1
            for q in range(k):
                if np.isfinite(best_d[q]) and (cutoff <= 0 or best_d[q] <= cut):
                    counts[pixel_cls[r0 + best_j[q] // size, c0 + best_j[q] % size]] += 1.0
        else:
            for a in range(size):
                for b in range(size):
                    j = a * size + b
                    dist[j] = _distance(rng, r0, c0, a, b, j, centre, pr, weight)
                    cls[j] = pixel_cls[r0 + a, c0 + b]
                    taken[j] = False
            for _ in range(k):  # k smallest, ties to the lower window index (as k argmin passes)
                m = -1
                mv = np.float32(np.inf)
                for j in range(ss):
                    if not taken[j] and (m < 0 or dist[j] < mv):
                        m, mv = j, dist[j]
                taken[m] = True
                if np.isfinite(mv) and (cutoff <= 0 or mv <= cut):
                    counts[cls[m]] += 1.0
        best_c, best_n = 1, counts[1]
        for q in range(2, n_classes):
            if counts[q] > best_n:
                best_c, best_n = q, counts[q]
        out[i] = best_c


def knn_vote_compiled(
    range_image: np.ndarray,
    probs: np.ndarray,
    point_range: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
    *,
    k: int = 5,
    size: int = 5,
    sigma: float = 1.0,
    cutoff: float = 1.0,
    n_classes: int = 3,
) -> np.ndarray:
    """Per-point classes (N,) int64 as ``knn_vote(range_image, probs.argmax(0), ...)`` gives, from the (C, H, W)
    pixel probabilities; range_image (H, W) <= 0 where empty; row -1: an invalid point (class 1)."""
    if size % 2 != 1 or size < 1:
        raise ValueError(f"window size must be odd, got {size}")
    if not 1 <= k <= size * size:
        raise ValueError(f"k must be in 1..{size * size}, got {k}")
    if n_classes < 2:
        raise ValueError("need at least 2 classes (0 is never predicted)")
    rng = np.asarray(range_image, dtype=np.float32)
    probs = np.ascontiguousarray(probs, dtype=np.float32)
    if rng.ndim != 2 or probs.ndim != 3 or probs.shape[1:] != rng.shape:
        raise ValueError(f"range_image (H, W) and probs (C, H, W) must agree, got {rng.shape}, {probs.shape}")
    H, W = rng.shape
    row = np.ascontiguousarray(row, dtype=np.int64)
    col = np.ascontiguousarray(col, dtype=np.int64)
    point_range = np.ascontiguousarray(point_range, dtype=np.float32)
    if not (row.shape == col.shape == point_range.shape) or row.ndim != 1:
        raise ValueError("point_range, row and col must be (N,) alike")
    ok = row >= 0
    if ((row >= H) | (ok & ((col < 0) | (col >= W)))).any():  # the kernel indexes the image without bounds checks
        raise ValueError(f"pixels outside the {H} x {W} image")
    rng = np.ascontiguousarray(np.where(rng > 0, rng, np.float32(np.inf)), dtype=np.float32)
    weight = (1.0 - gaussian_window(size, sigma)).to(torch.float32).numpy()
    out = np.empty(row.shape[0], dtype=np.int64)
    if size // 2 >= W:  # the kernel wraps a column once
        raise ValueError(f"window size {size} is wider than the {W}-column image")
    pixel_cls = _pixel_classes(probs, int(n_classes))
    h = size // 2
    _vote_kernel(_padded(rng, h, np.float32(np.inf)), _padded(pixel_cls, h, 0), point_range, row, col, weight, int(k),
                 h, float(cutoff), int(n_classes), out)  # fmt: skip
    return out


def _padded(a: np.ndarray, h: int, fill: float | np.floating) -> np.ndarray:
    """(H + 2h, W + 2h) copy of an (H, W) image: ``fill`` in the h rows above and below (off the sensor's
    field), the columns wrapped h each side (360 degrees), as the window reads them."""
    H, W = a.shape
    out = np.full((H + 2 * h, W + 2 * h), fill, dtype=a.dtype)
    out[h : h + H, h : h + W] = a
    if h:
        out[h : h + H, :h] = a[:, W - h :]
        out[h : h + H, W + h :] = a[:, :h]
    return out
