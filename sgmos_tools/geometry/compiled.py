"""A rigid transform for numba kernels: a pose's top rows as 12 scalars and one point through them.

Loop-invariant scalars stay in registers (a 4 x 4 array read inside a loop keeps LLVM from vectorising it), and
every kernel that moves points between frames writes the product in the same order, so their results agree to the
last bit. Not imported by the package: only compiled code needs it (numba stays a lazy import).
"""

from __future__ import annotations

import numpy as np

from ..native.jit import numba


@numba.njit(cache=True, nogil=True, inline="always")
def rigid_rows(T: np.ndarray) -> tuple[float, ...]:  # pragma: no cover - compiled
    """The top three rows of a 4 x 4 pose as 12 scalars."""
    return (T[0, 0], T[0, 1], T[0, 2], T[0, 3], T[1, 0], T[1, 1], T[1, 2], T[1, 3], T[2, 0], T[2, 1], T[2, 2],
            T[2, 3])  # fmt: skip


@numba.njit(cache=True, nogil=True, inline="always")
def apply_rigid(x: float, y: float, z: float, m: tuple[float, ...]) -> tuple[float, float, float]:  # pragma: no cover
    """The point (x, y, z) moved by ``m`` (`rigid_rows` of the pose): R p + t, summed left to right."""
    return (m[0] * x + m[1] * y + m[2] * z + m[3], m[4] * x + m[5] * y + m[6] * z + m[7],
            m[8] * x + m[9] * y + m[10] * z + m[11])  # fmt: skip


@numba.njit(cache=True, nogil=True)
def transform_rows(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """(N, 3) float64 points moved by the 4 x 4 pose T, one thread, in `apply_rigid`'s order."""
    m = rigid_rows(T)
    out = np.empty((xyz.shape[0], 3), dtype=np.float64)
    for i in range(xyz.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = apply_rigid(xyz[i, 0], xyz[i, 1], xyz[i, 2], m)
    return out
