"""Free-space images on the CPU (numpy, the reference backend): how far past each current point scan k saw.

For each valid pixel of the current range image, its point x0 is moved into scan k's frame (x_k = T_0^k x0, the
rigid inverse of T_k^0), projected with the sensor's one pixel function, and compared with the range scan k
measured in that pixel: (r_k - |x_k|) / |x_k|, clipped to [-1, 1]. Positive: scan k's ray passed the point and
hit something farther, so the point stands where scan k saw empty space (it moved in); negative: scan k saw
something in front (the point was hidden); about 0: the same surface. 0 where the current pixel or scan k's is
empty or the point falls outside scan k's image. This is the free-space test of the geometric method, as an
image the MOS module can read; unlike the LMNet residual it follows scan k's own rays, so a parked car's side
that scan k could not see reads "hidden", not "moved". The torch version (models/free_space.py) is tested to
agree.
"""

from __future__ import annotations

import numpy as np

from ..sensors.model import Sensor
from .modes import pixel_function


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """(4, 4) inverse of a rigid transform, R^T and -R^T t written elementwise (as the torch version does)."""
    T = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    for i in range(3):
        for j in range(3):
            out[i, j] = T[j, i]
        out[i, 3] = -(T[0, i] * T[0, 3] + T[1, i] * T[1, 3] + T[2, i] * T[2, 3])
    return out


def free_space_image(
    current: np.ndarray, previous: np.ndarray, T_prev_to_cur: np.ndarray, sensor: Sensor
) -> np.ndarray:
    """(H, W) float32 free-space image of ``current`` (5, H, W) against ``previous`` (5, H, W), T = T_k^0."""
    H, W = current.shape[1:]
    Ti = rigid_inverse(T_prev_to_cur)
    valid = current[0] > 0
    p = current[1:4].astype(np.float32).astype(np.float64)
    x, y, z = (Ti[i, 0] * p[0] + Ti[i, 1] * p[1] + Ti[i, 2] * p[2] + Ti[i, 3] for i in range(3))
    r, row, col, ok = pixel_function(sensor, "numpy")(x, y, z)
    ok = ok & valid
    rk = np.zeros((H, W), dtype=np.float64)
    rk[ok] = previous[0][row[ok].astype(np.int64), col[ok].astype(np.int64)]
    seen = ok & (rk > 0)
    out = np.zeros((H, W), dtype=np.float32)
    out[seen] = np.clip((rk[seen] - r[seen]) / r[seen], -1.0, 1.0)
    return out


def free_space_stack(ranges: np.ndarray, poses: np.ndarray, n: int, sensor: Sensor) -> np.ndarray:
    """(n, H, W) free-space images of scan 0 of ``ranges`` (S, 5, H, W) against scans 1..n; poses[k-1] = T_k^0."""
    return np.stack([free_space_image(ranges[0], ranges[k], poses[k - 1], sensor) for k in range(1, n + 1)])
