"""LMNet residual images in torch (training time, after augmentation): |r0 - r_k->0| / r0 on pixels valid in both,
or signed, (r_k->0 - r0) / r0 clipped to [-1, 1]: positive where the current point lies in space scan k saw through.

Scan k's points (the x, y, z of its range image) are moved into the current frame by T_k^0, rounded to float32
(as a stored scan is) and re-projected with the one projection formula through ASA's collision rule (nearest range
wins), so the result equals ``sgmos_tools.projection.residual.residual_image`` (numba, preprocessing) pixel for
pixel. Pixels empty in either image are 0.
"""

from __future__ import annotations

import torch

from ..sensors.model import Sensor
from .asa import _transform, asa_targets, scatter_to_grid


def reprojected_range(image: torch.Tensor, T: torch.Tensor, sensor: Sensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Range image (B, H, W) of the (B, 5, H, W) images' points moved by T (B, 4, 4), and its valid mask."""
    B, _, H, W = image.shape
    x, y, z = _transform(image[:, 1:4].reshape(B, 3, H * W), T)
    moved = torch.stack([x, y, z], dim=1).to(torch.float32)  # a stored scan is float32
    r = moved.to(torch.float64).pow(2).sum(dim=1).sqrt().to(torch.float32)
    eye = torch.eye(4, dtype=torch.float64, device=image.device).expand(B, 4, 4)
    targets = asa_targets(moved.reshape(B, 3, H, W), image[:, 0] > 0, eye, sensor)
    rk0, got = scatter_to_grid(r.reshape(B, 1, H, W), targets)
    return rk0[:, 0], got


def residual_images(
    ranges: torch.Tensor, rel_poses: torch.Tensor, n: int, sensor: Sensor, *, signed: bool = False
) -> torch.Tensor:
    """(B, n, H, W) residuals of scans 1..n of ``ranges`` (B, S, 5, H, W) against scan 0; rel_poses[:, k-1] = T_k^0;
    ``signed`` keeps which side of the current point scan k's surface lay."""
    r0 = ranges[:, 0, 0].to(torch.float32)
    valid0 = r0 > 0
    out = []
    for k in range(1, n + 1):
        rk0, got = reprojected_range(ranges[:, k], rel_poses[:, k - 1], sensor)
        both = valid0 & got
        den = torch.where(both, r0, torch.ones_like(r0))
        res = ((rk0 - r0) / den).clamp(-1.0, 1.0) if signed else (r0 - rk0).abs() / den
        out.append(torch.where(both, res, torch.zeros_like(res)))
    return torch.stack(out, dim=1).to(ranges.dtype)
