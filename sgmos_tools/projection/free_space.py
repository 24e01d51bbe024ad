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

from typing import Any

import numpy as np

from ..sensors.model import Sensor
from .modes import pixel_function


def into_frame_k(T: Any, x: Any, y: Any, z: Any) -> tuple[Any, Any, Any]:
    """Points (x, y, z) of the current frame moved into scan k's by the inverse of T = T_k^0 (..., 4, 4), entry by
    entry: x_k = R^T (x - t), written as R^T x - R^T t and summed left to right. One formula for numpy arrays and
    torch tensors, so both backends round alike (``geometry.invert`` takes R^T t by a matrix product, which rounds
    differently in the last bit)."""
    out = []
    for i in range(3):
        t = -(T[..., 0, i] * T[..., 0, 3] + T[..., 1, i] * T[..., 1, 3] + T[..., 2, i] * T[..., 2, 3])
        out.append(T[..., 0, i] * x + T[..., 1, i] * y + T[..., 2, i] * z + t)
    return out[0], out[1], out[2]


def free_space_image(
    current: np.ndarray, previous: np.ndarray, T_prev_to_cur: np.ndarray, sensor: Sensor
) -> np.ndarray:
    """(H, W) float32 free-space image of ``current`` (5, H, W) against ``previous`` (5, H, W), T = T_k^0."""
    H, W = current.shape[1:]
    valid = current[0] > 0
    p = current[1:4].astype(np.float32).astype(np.float64)
    x, y, z = into_frame_k(np.asarray(T_prev_to_cur, dtype=np.float64), p[0], p[1], p[2])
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
