"""Augmentations applied alike to every channel of every scan of a sample and to the relative poses.

One rigid transform A (a random y-flip F = diag(1, -1, 1, 1), a small yaw rotation and a translation jitter) moves
the points of all scans; each scan's points are re-projected with the one projection of the package, so range,
x, y, z and intensity (and the current scan's targets) stay together, and every relative pose becomes
T' = A T A^-1 (for the flip alone, F T F). Point drop masks random pixels of each scan (their targets are ignored).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..projection.modes import pixel_function
from ..sensors.model import Sensor

FLIP_Y = np.diag([1.0, -1.0, 1.0, 1.0])


def rigid(yaw: float, t: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    A = np.eye(4)
    A[:2, :2] = [[c, -s], [s, c]]
    A[:3, 3] = t
    return A


def conjugate_poses(poses: np.ndarray, A: np.ndarray) -> np.ndarray:
    """T' = A T A^-1 for each relative pose: the motion seen after moving every scan's points by A."""
    return A @ poses @ np.linalg.inv(A)


def transform_image(image: np.ndarray, A: np.ndarray, sensor: Sensor, extra: np.ndarray | None = None):
    """Move a range image's points by A and re-project them; ``extra`` (H, W) per-pixel values travel along.

    Returns the new (5, H, W) image and the new extra (0 where empty).
    """
    valid = image[0] > 0
    pts = image[1:5, valid].T.astype(np.float64)  # x, y, z, intensity
    xyz = pts[:, :3] @ A[:3, :3].T + A[:3, 3]
    index = reproject(xyz, sensor)
    hit = index >= 0
    src = index[hit]
    out = np.zeros_like(image)
    out[0] = -1.0
    out[1:4, hit] = xyz[src].T.astype(np.float32)
    out[0, hit] = np.linalg.norm(out[1:4, hit], axis=0)
    out[4, hit] = pts[src, 3]
    new_extra = None
    if extra is not None:
        new_extra = np.zeros(extra.shape, dtype=extra.dtype)
        new_extra[hit] = extra[valid][src]
    return out, new_extra


def reproject(xyz: np.ndarray, sensor: Sensor) -> np.ndarray:
    """(H, W) index of the point that wins each pixel (nearest range), -1 when empty.

    The package's one projection formula on numpy arrays: no numba here, because DataLoader workers are forked
    from a process whose OpenMP runtime cannot be used after a fork.
    """
    H, W = sensor.H, sensor.W
    r, row, col, ok = pixel_function(sensor)(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    idx = np.flatnonzero(ok)
    flat = row[idx].astype(np.int64) * W + col[idx].astype(np.int64)
    order = np.lexsort((idx, r[idx], flat))  # by pixel, then nearest range, then point order
    flat, idx = flat[order], idx[order]
    first = np.ones(flat.size, dtype=bool)
    first[1:] = flat[1:] != flat[:-1]
    index = np.full(H * W, -1, dtype=np.int64)
    index[flat[first]] = idx[first]
    return index.reshape(H, W)


def drop_pixels(image: np.ndarray, frac: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) bool mask of valid pixels to drop (about ``frac`` of them); sets those pixels empty in place."""
    drop = (image[0] > 0) & (rng.random(image.shape[1:]) < frac)
    image[:, drop] = 0.0
    image[0, drop] = -1.0
    return drop


@dataclass
class Augmenter:
    """Random flip / yaw / translation jitter / point drop, reproducible from (seed, epoch, item)."""

    seed: int = 0
    flip_p: float = 0.5
    yaw_deg: float = 5.0
    translation_std: tuple[float, float, float] = (0.2, 0.2, 0.05)
    drop_p: float = 0.5
    drop_max: float = 0.1

    def sample_transform(self, rng: np.random.Generator) -> tuple[np.ndarray, bool]:
        flip = bool(rng.random() < self.flip_p)
        yaw = np.radians(rng.uniform(-self.yaw_deg, self.yaw_deg))
        A = rigid(yaw, rng.normal(0.0, self.translation_std))
        return (A @ FLIP_Y if flip else A), flip

    def __call__(
        self,
        ranges: np.ndarray,
        poses: np.ndarray,
        target: np.ndarray,
        sensor: Sensor,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        A, _ = self.sample_transform(rng)
        return self.apply(ranges, poses, target, sensor, A, rng)

    def apply(
        self,
        ranges: np.ndarray,
        poses: np.ndarray,
        target: np.ndarray,
        sensor: Sensor,
        A: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply a given transform A to all scans and poses, then (with ``rng``) the random point drop."""
        out = np.empty_like(ranges)
        out[0], target = transform_image(ranges[0], A, sensor, target)
        for k in range(1, ranges.shape[0]):
            out[k], _ = transform_image(ranges[k], A, sensor)
        new_poses = conjugate_poses(np.asarray(poses, dtype=np.float64), A)
        if rng is not None and self.drop_p > 0:
            for k in range(out.shape[0]):
                if rng.random() < self.drop_p:
                    dropped = drop_pixels(out[k], rng.uniform(0.0, self.drop_max), rng)
                    if k == 0:
                        target[dropped] = 0
        return out, new_poses, target
