"""Back-projection and kNN vote over the range image (method.md section 7), in torch on any device.

Every point of the scan, winner of its pixel or not, looks at the S x S window of the range image around its pixel:
distance = |neighbour range - point range| times (1 - Gaussian(sigma), normalised to sum 1); empty pixels and rows
outside the image are infinitely far (columns wrap: the image spans 360 degrees); the centre pixel counts at the
point's own range (as in the RangeNet++ / SalsaNext post-processing). The k nearest vote, those farther than the
cutoff do not; the point takes the majority class among 1..n_classes-1 (ties: the lower class; no vote: class 1),
so class 0 never comes out. Points are processed in chunks so memory stays bounded.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F  # noqa: N812 (the usual torch alias)

CHUNK = 1 << 16


def gaussian_window(size: int, sigma: float, device: torch.device | str = "cpu") -> torch.Tensor:
    """(size * size,) 2D Gaussian normalised to sum 1, row-major."""
    ax = torch.arange(size, dtype=torch.float64, device=device) - (size - 1) / 2
    g = torch.exp(-(ax[:, None] ** 2 + ax[None, :] ** 2) / (2 * sigma * sigma))
    return (g / g.sum()).reshape(-1)


def _windows(image: torch.Tensor, half: int, fill: float) -> torch.Tensor:
    """(H * W, (2 half + 1)^2) values around every pixel, row-major; rows beyond the image are ``fill``,
    columns wrap around (the image spans 360 degrees)."""
    H, W = image.shape
    padded = F.pad(image[None, None].float(), (0, 0, half, half), value=fill)[0, 0].to(image.dtype)
    padded = torch.cat([padded[:, W - half :], padded, padded[:, :half]], dim=1)
    size = 2 * half + 1
    return padded.unfold(0, size, 1).unfold(1, size, 1).reshape(H * W, size * size)


def _k_smallest(dist: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The k smallest per row, ties to the lower column (as a stable sort would): k argmin passes, which is
    deterministic on every device (argmin returns the first minimum) and cheaper than sorting 25 columns."""
    work = dist.clone()
    vals, idx = [], []
    for _ in range(k):
        i = work.argmin(dim=1, keepdim=True)
        vals.append(work.gather(1, i))
        idx.append(i)
        work.scatter_(1, i, torch.inf)
    return torch.cat(vals, 1), torch.cat(idx, 1)


def knn_vote(
    range_image: torch.Tensor,
    pred: torch.Tensor,
    point_range: torch.Tensor,
    row: torch.Tensor,
    col: torch.Tensor,
    *,
    k: int = 5,
    size: int = 5,
    sigma: float = 1.0,
    cutoff: float = 1.0,
    n_classes: int = 3,
    chunk: int = CHUNK,
) -> torch.Tensor:
    """Per-point classes (N,) long from the per-pixel prediction ``pred`` (H, W) long.

    range_image (H, W): range per pixel, <= 0 where empty. point_range, row, col (N,): every point's own range
    and pixel (row -1: an invalid point, given class 1). cutoff <= 0 disables the cutoff.
    """
    if size % 2 != 1 or size < 1:
        raise ValueError(f"window size must be odd, got {size}")
    if not 1 <= k <= size * size:
        raise ValueError(f"k must be in 1..{size * size}, got {k}")
    if n_classes < 2:
        raise ValueError("need at least 2 classes (0 is never predicted)")
    if range_image.ndim != 2 or pred.shape != range_image.shape:
        raise ValueError(
            f"range_image and pred must be (H, W) alike, got {tuple(range_image.shape)}, {tuple(pred.shape)}"
        )
    W = range_image.shape[1]
    dev = range_image.device
    half = size // 2
    rng = range_image.to(torch.float32)
    rng = torch.where(rng > 0, rng, torch.inf)
    cls = pred.to(device=dev).clamp(0, n_classes - 1).to(torch.uint8 if n_classes <= 256 else torch.long)
    # every pixel's S x S neighbourhood, once per image: (H * W, S * S) ranges and classes
    nr_pix = _windows(rng, half, torch.inf)
    nc_pix = _windows(cls, half, 0)
    centre = (size * size) // 2
    weight = (1.0 - gaussian_window(size, sigma, dev)).to(torch.float32)  # > 0, so inf stays inf
    point_range = point_range.to(device=dev, dtype=torch.float32)
    row = row.to(device=dev, dtype=torch.long)
    col = col.to(device=dev, dtype=torch.long)
    n = point_range.shape[0]
    out = torch.ones(n, dtype=torch.long, device=dev)
    for s in range(0, n, chunk):
        r, c, pr = row[s : s + chunk], col[s : s + chunk], point_range[s : s + chunk]
        ok = r >= 0
        flat = torch.where(ok, r * W + c, 0)
        nr = nr_pix[flat]
        nr[:, centre] = pr
        dist = (nr - pr[:, None]).abs_().mul_(weight)  # empty neighbours: inf
        dist_k, pick = _k_smallest(dist, k)
        votes = torch.isfinite(dist_k)
        if cutoff > 0:
            votes &= dist_k <= cutoff
        voted = torch.gather(nc_pix[flat], 1, pick).long()
        counts = torch.zeros(r.shape[0], n_classes, dtype=torch.float32, device=dev)
        counts.scatter_add_(1, voted, votes.to(torch.float32))
        best = counts[:, 1:].argmax(dim=1) + 1
        out[s : s + chunk] = torch.where(ok, best, 1)
    return out
