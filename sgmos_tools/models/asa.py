"""Adjacent scan association (ASA, method.md section 3) in torch, batched, on any device.

The pixels of the previous range image are moved into the current frame by T_1^0, projected with the one
projection formula of the sensor's mode (``sgmos_tools.projection.modes.pixel_function``) and their feature
vectors scattered onto the current grid. When several source pixels land on one target pixel the one nearest
the sensor wins (a min-reduce on range, then a winner mask; exact range ties go to the lowest source pixel index
by a second min-reduce), so every target pixel receives at most one source and the result does not depend on
scatter order: identical between runs and devices. Pixels that receive nothing are 0.
On the CPU the same association runs compiled by default (asa_compiled.py, tested equal).
"""

from __future__ import annotations

import torch

from ..projection.modes import pixel_function
from ..sensors.model import Sensor
from .asa_grid import check_grid


def _transform(xyz: torch.Tensor, T: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Apply (B, 4, 4) transforms to (B, 3, N) points in float64, written elementwise (no device-specific GEMM)."""
    p = xyz.to(torch.float64)
    T = T.to(device=p.device, dtype=torch.float64)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    out = []
    for i in range(3):
        out.append(T[:, i, 0, None] * x + T[:, i, 1, None] * y + T[:, i, 2, None] * z + T[:, i, 3, None])
    return out[0], out[1], out[2]


def asa_targets(
    xyz_prev: torch.Tensor, valid_prev: torch.Tensor, T_prev_to_cur: torch.Tensor, sensor: Sensor
) -> torch.Tensor:
    """For each source pixel of the previous image, the flat target pixel (row * W + col) it wins, or -1.

    xyz_prev (B, 3, H, W), valid_prev (B, H, W) bool, T (B, 4, 4) -> (B, H * W) long; the targets of one
    image are unique (collisions already resolved by nearest range, then lowest source index).
    """
    check_grid(xyz_prev, T_prev_to_cur, sensor)
    B, _, H, W = xyz_prev.shape
    n = H * W
    dev = xyz_prev.device
    x, y, z = _transform(xyz_prev.reshape(B, 3, n), T_prev_to_cur)
    r, row, col, ok = pixel_function(sensor, "torch")(x, y, z)
    ok = ok & valid_prev.reshape(B, n).to(dev)
    # global target index over the batch, so one scatter handles every image
    offset = (torch.arange(B, device=dev, dtype=torch.long) * n)[:, None]
    target = (row.long() * W + col.long() + offset)[ok]
    src = torch.arange(B * n, device=dev, dtype=torch.long).reshape(B, n)[ok]
    rng = r[ok]
    best = torch.full((B * n,), torch.inf, dtype=torch.float64, device=dev)
    best.scatter_reduce_(0, target, rng, reduce="amin", include_self=True)
    near = rng == best[target]
    target, src = target[near], src[near]
    first = torch.full((B * n,), B * n, dtype=torch.long, device=dev)
    first.scatter_reduce_(0, target, src, reduce="amin", include_self=True)
    win = first[target] == src
    out = torch.full((B * n,), -1, dtype=torch.long, device=dev)
    out[src[win]] = target[win] - (src[win] // n) * n  # src unique: a plain assignment, no duplicate indices
    return out.reshape(B, n)


def scatter_to_grid(features_prev: torch.Tensor, targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Move (B, C, H, W) features along ``asa_targets`` output; returns (features on the new grid, hit mask)."""
    B, C, H, W = features_prev.shape
    n = H * W
    dev = features_prev.device
    source_of = torch.full((B, n), -1, dtype=torch.long, device=dev)
    hit = targets >= 0
    b = torch.arange(B, device=dev)[:, None].expand(B, n)[hit]
    s = torch.arange(n, device=dev)[None, :].expand(B, n)[hit]
    source_of[b, targets[hit]] = s  # targets unique per image: deterministic
    got = source_of >= 0
    idx = source_of.clamp(min=0)[:, None, :].expand(B, C, n)
    moved = torch.gather(features_prev.reshape(B, C, n), 2, idx) * got[:, None, :].to(features_prev.dtype)
    return moved.reshape(B, C, H, W), got.reshape(B, H, W)


def asa(
    features_prev: torch.Tensor,
    xyz_prev: torch.Tensor,
    valid_prev: torch.Tensor,
    T_prev_to_cur: torch.Tensor,
    sensor: Sensor,
    *,
    return_mask: bool = False,
    compiled: bool | None = None,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """F1->0: scatter the previous scan's (B, C, H, W) features onto the current grid (zeros where nothing lands).

    xyz_prev (B, 3, H, W) the x, y, z channels of the previous range image, valid_prev (B, H, W) bool its non-empty
    pixels, T_prev_to_cur (B, 4, 4) = T_1^0. With ``return_mask`` also the (B, H, W) bool of pixels that received.
    ``compiled``: the compiled CPU form (None: on CPU float32 / float64 tensors; False: always this torch form).
    """
    if features_prev.shape[0] != xyz_prev.shape[0] or features_prev.shape[2:] != xyz_prev.shape[2:]:
        raise ValueError(
            f"features {tuple(features_prev.shape)} and xyz {tuple(xyz_prev.shape)} must share batch and grid"
        )
    if compiled is None:
        compiled = all(t.device.type == "cpu" and t.dtype in (torch.float32, torch.float64)
                       for t in (features_prev, xyz_prev))  # fmt: skip
    if compiled:
        from .asa_compiled import asa_compiled

        moved, got = asa_compiled(features_prev, xyz_prev, valid_prev, T_prev_to_cur, sensor)
    else:
        targets = asa_targets(xyz_prev, valid_prev, T_prev_to_cur, sensor)
        moved, got = scatter_to_grid(features_prev, targets)
    return (moved, got) if return_mask else moved
