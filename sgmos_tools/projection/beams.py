"""The beam-aware projection (projection 'beams'), written once for every backend like spherical.py.

Row: the point's ``ring`` when the driver gave one (through the table's ring_to_row), else the beam of the table
nearest the point's elevation seen from the beam origin (Ouster: ``atan2(z - lidar_z, rho - beam_origin)``).
Column: the firing yaw, i.e. the point's yaw corrected by that beam's azimuth offset; with an Ouster beam origin
at distance n from the axis, a beam fired at yaw psi with offset a reaches the point
``n (cos psi, sin psi) + rho' (cos(psi + a), sin(psi + a))``, so ``psi = yaw - atan2(rho' sin a, n + rho' cos a)``
with ``rho' = -n cos a + sqrt(rho^2 - n^2 sin^2 a)``. The firing column is the nearest integer of
``W (0.5 - psi / 2 pi)`` (the uniform projection's column convention, where firings sit on integers), and the
destaggered column adds the row's pixel shift, modulo W. All backends compute in float64.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..sensors.model import Sensor

BeamPixelFn = Callable[..., tuple[Any, Any, Any, Any]]


def make_beam_pixel(
    atan2: Callable[[Any, Any], Any],
    sqrt: Callable[[Any], Any],
    cos: Callable[[Any], Any],
    sin: Callable[[Any], Any],
    floor: Callable[[Any], Any],
    clip: Callable[[Any, float, float], Any],
    finite: Callable[[Any], Any],
    where: Callable[[Any, Any, Any], Any],
    searchsorted: Callable[[Any, Any], Any],
    take: Callable[[Any, Any], Any],
) -> BeamPixelFn:
    """Return ``pixel(x, y, z, ring, tables..., W, min_range, max_range) -> (r, row, col, valid)``.

    Tables (float64 arrays of :meth:`BeamTable.arrays`): boundaries, azimuth, shift, ring_to_row; scalars
    beam_origin and lidar_z in metres. ``ring`` < 0 (or not a ring of the table) means: use the nearest beam.
    ``searchsorted(a, v)`` and ``take(a, i)`` return floats; row and col come back as floats, like spherical.py.
    """

    def pixel(
        x: Any,
        y: Any,
        z: Any,
        ring: Any,
        boundaries: Any,
        azimuth: Any,
        shift: Any,
        ring_to_row: Any,
        beam_origin: float,
        lidar_z: float,
        H: int,
        W: int,
        min_range: float,
        max_range: float,
    ) -> tuple[Any, Any, Any, Any]:
        r = sqrt(x * x + y * y + z * z)
        valid = finite(r) & (r > 0.0) & (r > min_range) & (r <= max_range)
        xs = where(valid, x, 1.0)
        ys = where(valid, y, 0.0)
        zs = where(valid, z, 0.0)
        rho = sqrt(xs * xs + ys * ys)
        elevation = atan2(zs - lidar_z, rho - beam_origin)
        nearest = (H - 1.0) - searchsorted(boundaries, elevation)
        has_ring = (ring >= 0.0) & (ring < H)
        from_ring = take(ring_to_row, clip(where(has_ring, ring, 0.0), 0.0, H - 1.0))
        row = where(has_ring, from_ring, nearest)
        a = take(azimuth, row)
        ca, sa = cos(a), sin(a)
        n = beam_origin
        rho_b = -n * ca + sqrt(clip(rho * rho - n * n * sa * sa, 0.0, math.inf))
        psi = atan2(ys, xs) - atan2(rho_b * sa, n + rho_b * ca)
        fire = floor(W * (0.5 - psi / (2.0 * math.pi)) + 0.5)
        col = fire + take(shift, row)
        col = col - W * floor(col / W)
        return r, row, col, valid

    return pixel


def _np_take(a: np.ndarray, i: Any) -> Any:
    return np.take(a, np.asarray(i).astype(np.int64))


def _np_searchsorted(a: np.ndarray, v: Any) -> Any:
    return np.searchsorted(a, v).astype(np.float64)


def numpy_beam_pixel() -> BeamPixelFn:
    """The formula on numpy arrays: the reference backend."""
    return make_beam_pixel(
        np.arctan2, np.sqrt, np.cos, np.sin, np.floor, np.clip, np.isfinite, np.where, _np_searchsorted, _np_take
    )


def torch_beam_pixel() -> BeamPixelFn:
    """The formula on torch tensors (float64), on any device; tables as float64 tensors on that device."""
    import torch

    def searchsorted(a: Any, v: Any) -> Any:
        return torch.searchsorted(a, v.contiguous()).to(torch.float64)

    def take(a: Any, i: Any) -> Any:
        return a[i.long()]

    return make_beam_pixel(
        torch.atan2, torch.sqrt, torch.cos, torch.sin, torch.floor, torch.clamp, torch.isfinite, torch.where,
        searchsorted, take,
    )  # fmt: skip


def table_args(sensor: Sensor) -> tuple[Any, ...]:
    """(boundaries, azimuth, shift, ring_to_row, beam_origin, lidar_z) of a sensor with beams, float64 numpy."""
    if sensor.beams is None:
        raise ValueError(f"sensor {sensor.name!r} has no beam table")
    a = sensor.beams.arrays()
    return (
        np.ascontiguousarray(a["boundaries"], dtype=np.float64),
        np.ascontiguousarray(a["azimuth"], dtype=np.float64),
        np.ascontiguousarray(a["shift"], dtype=np.float64),
        np.ascontiguousarray(a["ring_to_row"], dtype=np.float64),
        float(sensor.beams.beam_origin_m),
        float(sensor.beams.lidar_z_m),
    )
