"""Scan windows: a scan's stored range image with its previous scans' and their relative poses (torch-free)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..geometry import relative_pose
from .reader import SequenceStore

WINDOW_RULE = "mirrored"  # recorded with cached residuals: a cache made under another rule is not used


def previous_index(t: int, k: int, length: int | None = None) -> int:
    """The k-th adjacent scan of scan t: the k-th previous one, or for the first scans of a sequence (t < k) the
    k-th next one (clamped to the last of ``length`` scans). A scan paired with itself would show no motion at
    all while its labels say what moved: training on it teaches class instead of motion, and the first scan of a
    log would be labelled by class alone. Without ``length`` the next scan is taken to exist."""
    if t - k >= 0:
        return t - k
    nxt = t + k
    return nxt if length is None else min(nxt, length - 1)


def scan_inputs(
    store: SequenceStore, t: int, n_scans: int = 2, relative: Callable[[int, int], np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(S, 5, H, W) float32 stored range images (scan 0 = t, k = k-th adjacent, see `previous_index`) and
    (S-1, 4, 4) T_k^0 poses: from the store's poses, or ``relative(k, t)`` (T_t<-k, e.g. refined per pair)."""
    idx = [previous_index(t, k, len(store)) for k in range(n_scans)]
    ranges = np.stack([np.asarray(store.range_image(i, mmap=True)) for i in idx]).astype(np.float32, copy=False)
    if n_scans < 2:
        return ranges, np.zeros((0, 4, 4))
    if relative is not None:
        poses = np.stack([relative(i, t) for i in idx[1:]])
    else:
        T0 = store.pose(t)
        poses = np.stack([relative_pose(T0, store.pose(i)) for i in idx[1:]])
    return ranges, poses.astype(np.float64)
