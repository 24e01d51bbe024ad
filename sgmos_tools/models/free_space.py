"""Free-space images in torch (training time, after augmentation; any device): projection/free_space.py's
definition, batched, through its one transform into scan k's frame. Each current point moved into scan k's frame
and projected there; (r_k - |x_k|) / |x_k| clipped to [-1, 1], positive where scan k saw through the point, 0 where
either pixel is empty.
"""

from __future__ import annotations

import torch

from ..projection.free_space import into_frame_k
from ..projection.modes import pixel_function
from ..sensors.model import Sensor


def free_space_images(ranges: torch.Tensor, rel_poses: torch.Tensor, n: int, sensor: Sensor) -> torch.Tensor:
    """(B, n, H, W) free-space images of scan 0 of ``ranges`` (B, S, 5, H, W) against scans 1..n;
    rel_poses[:, k-1] = T_k^0."""
    B, _, _, H, W = ranges.shape
    cur = ranges[:, 0]
    valid = (cur[:, 0] > 0).reshape(B, H * W)
    p = cur[:, 1:4].to(torch.float32).to(torch.float64).reshape(B, 3, H * W)
    pixel = pixel_function(sensor, "torch")
    out = []
    for k in range(1, n + 1):
        T = rel_poses[:, k - 1].to(torch.float64)[:, None]  # (B, 1, 4, 4): each entry broadcasts over the pixels
        x, y, z = into_frame_k(T, p[:, 0], p[:, 1], p[:, 2])
        r, row, col, ok = pixel(x, y, z)
        ok = ok & valid
        flat = (row.long().clamp(0, H - 1) * W + col.long().clamp(0, W - 1)).where(ok, torch.zeros_like(row.long()))
        rk = torch.gather(ranges[:, k, 0].reshape(B, H * W).to(torch.float64), 1, flat)
        seen = ok & (rk > 0)
        val = ((rk - r) / torch.where(seen, r, torch.ones_like(r))).clamp(-1.0, 1.0)
        out.append(torch.where(seen, val, torch.zeros_like(val)).to(torch.float32).reshape(B, H, W))
    return torch.stack(out, dim=1).to(ranges.dtype)
