"""Preconditions of the calls into native code (KISS-ICP's C++, Open3D, numba kernels), checked in Python first.

Native code does not raise on a bad array: KISS-ICP / Sophus abort the process on NaN, numba kernels are
compiled without bounds checks (a wrong shape reads or writes out of bounds), and Open3D's searches are
undefined on NaN. Every wrapper that calls one passes its arrays through :func:`native_array`, which gives a
C-contiguous array of the kernel's dtype or raises :class:`InputError` (a one-line error, never a signal).
The list of calls and what each checks is in docs/robust.md.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def native_array(
    a: object,
    what: str,
    *,
    dtype: np.dtype | type,
    shape: tuple[int | None, ...],
    finite: bool = False,
) -> np.ndarray:
    """``a`` as a C-contiguous ``dtype`` array of ``shape`` (None: any size on that axis), finite when asked."""
    arr = np.asarray(a)
    if arr.dtype.kind not in "biuf":
        raise InputError(None, f"{what}: numeric array expected, got dtype {arr.dtype}")
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape, strict=False)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(None, f"{what}: shape {want} expected, got {arr.shape}")
    out = np.ascontiguousarray(arr, dtype=dtype)
    if finite and out.dtype.kind == "f":
        bad = int(np.count_nonzero(~np.isfinite(out)))
        if bad:
            raise InputError(None, f"{what}: {bad} non-finite values")
    return out


def same_length(what: str, *arrays: np.ndarray) -> int:
    """The common length of ``arrays`` (first axis); raises when they differ (a kernel would overrun)."""
    n = {int(np.shape(a)[0]) for a in arrays}
    if len(n) != 1:
        raise InputError(None, f"{what}: arrays of different lengths {sorted(n)}")
    return n.pop()


def positive(value: float, what: str) -> float:
    """``value`` as a finite positive float (voxel sizes, radii)."""
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise InputError(None, f"{what} must be a finite positive number, got {value}")
    return v
