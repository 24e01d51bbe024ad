"""Scan windows: a scan's stored range image with its previous scans' and their relative poses (torch-free)."""

from __future__ import annotations

import numpy as np

from ..geometry import relative_pose
from .reader import SequenceStore


def previous_index(t: int, k: int) -> int:
    """The k-th previous scan of scan t; the first scans of a sequence use scan 0 (identity motion)."""
    return max(t - k, 0)


def scan_inputs(store: SequenceStore, t: int, n_scans: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(S, 5, H, W) float32 stored range images (scan 0 = t, k = k-th previous) and (S-1, 4, 4) T_k^0 poses."""
    idx = [previous_index(t, k) for k in range(n_scans)]
    ranges = np.stack([np.asarray(store.range_image(i, mmap=True)) for i in idx]).astype(np.float32, copy=False)
    T0 = store.pose(t)
    poses = np.stack([relative_pose(T0, store.pose(i)) for i in idx[1:]]) if n_scans > 1 else np.zeros((0, 4, 4))
    return ranges, poses.astype(np.float64)
