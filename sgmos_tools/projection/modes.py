"""The per-point pixel function of a sensor's projection mode, for code that projects outside `project()`.

ASA (torch), training augmentation and the detector's refinement (numpy) reproject points; they go through
:func:`pixel_function` so that a store in the 'beams' mode is never reprojected with the uniform formula.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..sensors.model import Sensor
from .beams import numpy_beam_pixel, table_args, torch_beam_pixel
from .spherical import numpy_pixel, torch_pixel

_NUMPY = numpy_pixel()
_NUMPY_BEAMS = numpy_beam_pixel()


def pixel_function(sensor: Sensor, backend: str = "numpy") -> Callable[..., tuple[Any, Any, Any, Any]]:
    """``f(x, y, z, ring=None) -> (r, row, col, valid)`` in ``sensor``'s mode; backend 'numpy' or 'torch'."""
    H, W, lo, hi = sensor.H, sensor.W, float(sensor.min_range), float(sensor.max_range)
    if backend not in ("numpy", "torch"):
        raise ValueError(f"unknown backend {backend!r}")
    if sensor.projection == "uniform":
        fn = _NUMPY if backend == "numpy" else torch_pixel()
        up, down = sensor.fov_up_rad, sensor.fov_down_rad

        def uniform(x: Any, y: Any, z: Any, ring: Any = None) -> tuple[Any, Any, Any, Any]:
            return fn(x, y, z, up, down, H, W, lo, hi)

        return uniform
    tables = table_args(sensor)
    if backend == "numpy":
        import numpy as np

        def beams_np(x: Any, y: Any, z: Any, ring: Any = None) -> tuple[Any, Any, Any, Any]:
            rg = np.full(np.shape(x), -1.0) if ring is None else np.asarray(ring, dtype=np.float64)
            return _NUMPY_BEAMS(x, y, z, rg, *tables, H, W, lo, hi)

        return beams_np
    import torch

    tfn = torch_beam_pixel()

    def beams_torch(x: Any, y: Any, z: Any, ring: Any = None) -> tuple[Any, Any, Any, Any]:
        dev = x.device
        arrs = [torch.as_tensor(t, dtype=torch.float64, device=dev) for t in tables[:4]]
        rg = torch.full_like(x, -1.0, dtype=torch.float64) if ring is None else ring.to(torch.float64)
        return tfn(x, y, z, rg, *arrs, tables[4], tables[5], H, W, lo, hi)

    return beams_torch
