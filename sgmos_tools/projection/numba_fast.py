"""Branch-free atan2/asin for numba, so the per-point projection loop auto-vectorises (SIMD) on the CPU.

Scalar libm calls stop LLVM from vectorising a loop; these are fdlibm's atan/asin polynomials (a few ulp, far
below the guard below) with selects instead of branches. ``fast_uv`` is spherical.py's formula built from them,
returning the continuous image coordinates (v, u) so the kernel can floor them and spot the rare point within
``GUARD`` pixels of a pixel edge: that point is recomputed with libm, so the floor is the reference's.
"""

from __future__ import annotations

import math
import types

import numpy as np

from ..native.jit import numba
from .spherical import make_spherical_pixel, scalar_ops

#: pixels: a coordinate this close to an integer is recomputed with libm (the approximation errs < 1e-12 px)
GUARD = 1e-9

_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PI_HI = 3.14159265358979311600e00
_PI_LO = 1.22464679914735317720e-16
_ATAN_HALF_HI = 4.63647609000806093515e-01
_ATAN_HALF_LO = 2.26987774529616870924e-17
_ATAN_ONE_HI = 7.85398163397448278999e-01
_ATAN_ONE_LO = 3.06161699786838301793e-17
_AT = (
    3.33333333333329318027e-01,
    -1.99999999998764832476e-01,
    1.42857142725034663711e-01,
    -1.11111104054623557880e-01,
    9.09088713343650656196e-02,
    -7.69187620504482999495e-02,
    6.66107313738753120669e-02,
    -5.83357013379057348645e-02,
    4.97687799461593236017e-02,
    -3.65315727442169155270e-02,
    1.62858201153657823623e-02,
)
_PS = (
    1.66666666666666657415e-01,
    -3.25565818622400915405e-01,
    2.01212532134862925881e-01,
    -4.00555345006794114027e-02,
    7.91534994289814532176e-04,
    3.47933107596021167570e-05,
)
_QS = (-2.40339491173441421878e00, 2.02094576023350569471e00, -6.88283971605453293030e-01, 7.70381505559019352791e-02)
_A0, _A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10 = _AT
_P0, _P1, _P2, _P3, _P4, _P5 = _PS
_Q1, _Q2, _Q3, _Q4 = _QS

_jit = numba.njit(cache=True, inline="always", error_model="numpy")


@_jit
def atan2_fast(y: float, x: float) -> float:  # pragma: no cover - compiled
    """atan2(y, x) as fdlibm (signed zeros included) without branches: one division, one polynomial."""
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    mx = ay if swap else ax
    mn = ax if swap else ay
    # mn / mx in [0, 1], reduced as fdlibm's atan: [0, 7/16), [7/16, 11/16), [11/16, 1]
    mid = mn * 16.0 > 7.0 * mx
    top = mn * 16.0 > 11.0 * mx
    num = (mn - mx) if top else ((2.0 * mn - mx) if mid else mn)
    den = (mn + mx) if top else ((2.0 * mx + mn) if mid else mx)
    den = den if mx > 0.0 else 1.0
    t = num / den
    hi = _ATAN_ONE_HI if top else (_ATAN_HALF_HI if mid else 0.0)
    lo = _ATAN_ONE_LO if top else (_ATAN_HALF_LO if mid else 0.0)
    z = t * t
    w = z * z
    s1 = z * (_A0 + w * (_A2 + w * (_A4 + w * (_A6 + w * (_A8 + w * _A10)))))
    s2 = w * (_A1 + w * (_A3 + w * (_A5 + w * (_A7 + w * _A9))))
    a = hi - ((t * (s1 + s2) - lo) - t)
    a = (_PIO2_HI - (a - _PIO2_LO)) if swap else a
    a = (_PI_HI - (a - _PI_LO)) if math.copysign(1.0, x) < 0.0 else a
    return math.copysign(a, y)


@_jit
def asin_fast(s: float) -> float:  # pragma: no cover - compiled
    """asin(s) as fdlibm (one rational for both halves) without branches; |s| > 1 is clamped."""
    a = min(abs(s), 1.0)
    big = a >= 0.5
    t = (1.0 - a) * 0.5 if big else a * a
    p = t * (_P0 + t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5)))))
    q = 1.0 + t * (_Q1 + t * (_Q2 + t * (_Q3 + t * _Q4)))
    w = p / q
    sq = math.sqrt(t)
    r = (_PIO2_HI - (2.0 * (sq + sq * w) - _PIO2_LO)) if big else (a + a * w)
    return math.copysign(r, s)


@_jit
def _identity(x: float) -> float:  # pragma: no cover - compiled
    return x


@_jit
def _no_clip(x: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    return x


@_jit
def _clip(x: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    return min(max(x, lo), hi)


@_jit
def _finite(x: float) -> bool:  # pragma: no cover - compiled
    return math.isfinite(x)


@_jit
def _where(cond: bool, a: float, b: float) -> float:  # pragma: no cover - compiled
    return a if cond else b


# spherical.py's formula with the fast angles, and floor/clamp left to the caller: returns (r, v, u, valid)
fast_uv = _jit(make_spherical_pixel(atan2_fast, asin_fast, math.sqrt, _identity, _clip, _finite, _where, _no_clip))


@_jit
def floor_uv(v: float, u: float, H: int, W: int) -> tuple[np.int32, np.int32, bool]:  # pragma: no cover - compiled
    """(row, col, near) of `fast_uv`'s continuous (v, u): floored and clamped to an (H, W) image as the formula's
    clip(floor(.)), and whether either lies within GUARD pixels of a pixel edge (then recompute it with libm)."""
    fv = math.floor(v)
    fu = math.floor(u)
    near = (v - fv < GUARD) | (fv + 1.0 - v < GUARD) | (u - fu < GUARD) | (fu + 1.0 - u < GUARD)
    return np.int32(min(max(fv, 0.0), H - 1.0)), np.int32(min(max(fu, 0.0), W - 1.0)), near


# spherical.py's formula with libm's angles, for scalars: the reference the fast path falls back to (and the one
# every kernel that projects one point at a time calls); the small Python helpers of scalar_ops are jitted here
_ops = tuple(numba.njit(cache=True)(f) if isinstance(f, types.FunctionType) else f for f in scalar_ops())
pixel_libm = numba.njit(cache=True)(make_spherical_pixel(*_ops))
