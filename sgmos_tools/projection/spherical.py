"""The spherical projection of method.md section 2, written once for every backend.

`make_spherical_pixel` builds the per-point maths from elementwise operations passed in, so the numba kernel
(``math`` functions on scalars), the torch backend (tensor ops, CPU or CUDA) and the numpy reference all run the
very same formula. All backends compute in float64.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

PixelFn = Callable[..., tuple[Any, Any, Any, Any]]


def make_spherical_pixel(
    atan2: Callable[[Any, Any], Any],
    asin: Callable[[Any], Any],
    sqrt: Callable[[Any], Any],
    floor: Callable[[Any], Any],
    clip: Callable[[Any, float, float], Any],
    finite: Callable[[Any], Any],
    where: Callable[[Any, Any, Any], Any],
    image_clip: Callable[[Any, float, float], Any] | None = None,
) -> PixelFn:
    """Return ``pixel(x, y, z, fov_up, fov_down, H, W, min_range, max_range) -> (r, row, col, valid)``.

    Angles in radians. ``row``/``col`` are floored and clamped to the image (as floats); ``valid`` is false for
    NaN, Inf, zero-range points and points outside (min_range, max_range]; those must never win a pixel.
    ``image_clip`` (default ``clip``) clamps row/col; the numba fast path passes identities for it and ``floor``
    to get the continuous (v, u) of this same formula (numba_fast.py).
    """
    clip_rc = clip if image_clip is None else image_clip

    def pixel(
        x: Any,
        y: Any,
        z: Any,
        fov_up: float,
        fov_down: float,
        H: int,
        W: int,
        min_range: float,
        max_range: float,
    ) -> tuple[Any, Any, Any, Any]:
        r = sqrt(x * x + y * y + z * z)
        valid = finite(r) & (r > 0.0) & (r > min_range) & (r <= max_range)
        safe_r = where(valid, r, 1.0)
        yaw = atan2(where(valid, y, 0.0), where(valid, x, 1.0))
        pitch = asin(clip(where(valid, z, 0.0) / safe_r, -1.0, 1.0))
        u = 0.5 * (1.0 - yaw / math.pi) * W
        v = (1.0 - (pitch - fov_down) / (fov_up - fov_down)) * H
        col = clip_rc(floor(u), 0.0, W - 1.0)
        row = clip_rc(floor(v), 0.0, H - 1.0)
        return r, row, col, valid

    return pixel


def _scalar_clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _scalar_where(cond: bool, a: float, b: float) -> float:
    return a if cond else b


def _scalar_floor(x: float) -> float:
    return float(math.floor(x))


def scalar_ops() -> tuple[Callable[..., Any], ...]:
    """Plain-float operations, for the numba kernel (which jits the helpers)."""
    return (math.atan2, math.asin, math.sqrt, _scalar_floor, _scalar_clip, math.isfinite, _scalar_where)


def numpy_pixel() -> PixelFn:
    """The formula on numpy arrays: the reference backend."""
    import numpy as np

    return make_spherical_pixel(np.arctan2, np.arcsin, np.sqrt, np.floor, np.clip, np.isfinite, np.where)


def torch_pixel() -> PixelFn:
    """The formula on torch tensors (float64), on any device."""
    import torch

    return make_spherical_pixel(
        torch.atan2, torch.asin, torch.sqrt, torch.floor, torch.clamp, torch.isfinite, torch.where
    )
