"""The grid check both forms of ASA make before indexing: previous images of the sensor's grid, one (4, 4) each."""

from __future__ import annotations

import torch

from ..sensors.model import Sensor


def check_grid(xyz_prev: torch.Tensor, T_prev_to_cur: torch.Tensor, sensor: Sensor) -> None:
    """Refuse previous images not of the sensor's grid, or transforms not one (4, 4) per image (both forms)."""
    B, _, H, W = xyz_prev.shape
    if sensor.H != H or sensor.W != W:
        raise ValueError(f"range image is {H}x{W} but the sensor {sensor.name!r} is {sensor.H}x{sensor.W}")
    if T_prev_to_cur.shape != (B, 4, 4):
        raise ValueError(f"T_prev_to_cur must be ({B}, 4, 4), got {tuple(T_prev_to_cur.shape)}")
