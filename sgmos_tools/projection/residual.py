"""LMNet residual images on the CPU (numba projection, for preprocessing): |r0 - r_k->0| / r0, 0 where either is empty;
signed: (r_k->0 - r0) / r0 clipped to [-1, 1], positive where the current point lies in space scan k saw through.

r_k->0 is scan k's range image re-projected after moving its points into the current frame by T_k^0, with the
package's one projection (``project``); the torch version (models/residual.py) is tested to agree pixel for pixel.
"""

from __future__ import annotations

import numpy as np

from ..sensors.model import Sensor
from . import project


def moved_points(image: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N, 4) float32 points (x, y, z, intensity) of a (5, H, W) range image's valid pixels, moved by T (4, 4)."""
    valid = image[0] > 0
    p = image[1:5, valid].astype(np.float64)
    T = np.asarray(T, dtype=np.float64)
    out = np.empty((p.shape[1], 4), dtype=np.float32)
    for i in range(3):  # elementwise, in the order torch's ASA uses, so both round alike
        out[:, i] = T[i, 0] * p[0] + T[i, 1] * p[1] + T[i, 2] * p[2] + T[i, 3]
    out[:, 3] = p[3]
    return out


def residual_image(
    current: np.ndarray, previous: np.ndarray, T_prev_to_cur: np.ndarray, sensor: Sensor, *, signed: bool = False
) -> np.ndarray:
    """(H, W) float32 residual of ``previous`` (5, H, W) against ``current`` (5, H, W); ``signed`` keeps the side."""
    rk0 = project(moved_points(previous, T_prev_to_cur), sensor).image[0]
    r0 = current[0].astype(np.float32)
    both = (r0 > 0) & (rk0 > 0)
    out = np.zeros(r0.shape, dtype=np.float32)
    if signed:  # the sign tells a point that appeared in front (moved in) from one uncovered behind it
        out[both] = np.clip((rk0[both] - r0[both]) / r0[both], np.float32(-1), np.float32(1))
    else:
        out[both] = np.abs(r0[both] - rk0[both]) / r0[both]
    return out


def residual_stack(
    ranges: np.ndarray, poses: np.ndarray, n: int, sensor: Sensor, *, signed: bool = False
) -> np.ndarray:
    """(n, H, W) residuals of scans 1..n of ``ranges`` (S, 5, H, W); poses[k-1] = T_k^0."""
    return np.stack(
        [residual_image(ranges[0], ranges[k], poses[k - 1], sensor, signed=signed) for k in range(1, n + 1)]
    )
