"""A bird's-eye picture of a map: static points coloured by height, removed points in red, drawn with numpy and
saved with Pillow (headless: no display, no matplotlib backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.atomic import atomic_open

# a perceptual blue -> green -> yellow ramp (viridis anchors)
_RAMP = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]],
    dtype=np.float64,
)
REMOVED_RGB = (230, 30, 30)
BACKGROUND_RGB = (12, 12, 16)


def height_colours(z: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours by height, stretched between the 2nd and 98th percentile."""
    if z.size == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    lo, hi = np.percentile(z, [2, 98])
    t = np.clip((z - lo) / max(hi - lo, 1e-6), 0, 1) * (len(_RAMP) - 1)
    pos = np.arange(len(_RAMP))
    return np.stack([np.interp(t, pos, _RAMP[:, c]) for c in range(3)], axis=1).astype(np.uint8)


def render_birdseye(
    static_xyz: np.ndarray, removed_xyz: np.ndarray | None = None, *, size: int = 1600, margin: int = 8
) -> np.ndarray:
    """(H, W, 3) uint8 top view, x to the right, y up, framing the central 99 % of the points; the highest static
    point wins a pixel, removed points are drawn on top as red 2 x 2 dots."""
    static_xyz = np.asarray(static_xyz, dtype=np.float64).reshape(-1, 3)
    removed = np.zeros((0, 3)) if removed_xyz is None else np.asarray(removed_xyz, dtype=np.float64).reshape(-1, 3)
    both = np.concatenate([static_xyz[:, :2], removed[:, :2]])
    if both.shape[0] == 0:
        return np.full((size, size, 3), BACKGROUND_RGB, dtype=np.uint8)
    # frame the central 99 % of the points, so a few far returns do not shrink the map to a dot
    lo, hi = np.percentile(both, 0.5, axis=0), np.percentile(both, 99.5, axis=0)
    extent = np.maximum(hi - lo, 1e-3)
    scale = (size - 2 * margin) / extent.max()
    W = int(np.ceil(extent[0] * scale)) + 2 * margin
    H = int(np.ceil(extent[1] * scale)) + 2 * margin
    img = np.empty((H, W, 3), dtype=np.uint8)
    img[:] = BACKGROUND_RGB

    def pixels(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = ((xy[:, 0] - lo[0]) * scale).astype(np.int64) + margin
        v = H - 1 - margin - ((xy[:, 1] - lo[1]) * scale).astype(np.int64)
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        return v[inside], u[inside], inside

    if static_xyz.shape[0]:
        order = np.argsort(static_xyz[:, 2], kind="stable")  # later (higher) points overwrite lower ones
        v, u, inside = pixels(static_xyz[order])
        img[v, u] = height_colours(static_xyz[order, 2])[inside]
    if removed.shape[0]:
        v, u, _ = pixels(removed)
        for dv, du in ((0, 0), (0, 1), (1, 0), (1, 1)):  # 2 x 2 dots: removed points stay visible
            img[np.minimum(v + dv, H - 1), np.minimum(u + du, W - 1)] = REMOVED_RGB
    return img


def save_png(path: str | Path, image: np.ndarray) -> None:
    """Write an RGB image as PNG atomically."""
    from PIL import Image

    with atomic_open(path, "wb") as f:
        Image.fromarray(image, mode="RGB").save(f, format="PNG")
