"""A bird's-eye view of a whole sequence: accumulated points in the map frame, moving ones in colour (Pillow)."""

from __future__ import annotations

import numpy as np

from ..store.reader import SequenceStore
from .colors import MOVING_CLASS_RGB, MOVING_RGB
from .labels import LabelFn, is_moving


def bev_picture(
    store: SequenceStore,
    frames: list[int],
    *,
    labels: LabelFn | None = None,
    label_name: str = "",
    size: int = 900,
    margin: float = 30.0,
    max_range: float = 50.0,
):
    """A PIL image: static points grey by density, moving points coloured by class (red when only moving/static
    is known), the ego path in yellow. Map frame seen from above, x to the right."""
    from PIL import Image, ImageDraw

    poses = store.poses[frames]
    path = poses[:, :2, 3]
    lo, hi = path.min(axis=0) - margin, path.max(axis=0) + margin
    extent = float(max(hi - lo))
    scale = size / extent  # pixels per metre
    hi = lo + extent
    count = np.zeros((size, size), dtype=np.float64)
    moving_rgb = np.zeros((size, size, 3), dtype=np.uint8)
    moving_hit = np.zeros((size, size), dtype=bool)

    def to_pix(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        col = ((xy[:, 0] - lo[0]) * scale).astype(np.int64)
        row = ((hi[1] - xy[:, 1]) * scale).astype(np.int64)
        return row, col

    n_moving = 0
    for k, i in enumerate(frames):
        pts = store.points(i)
        keep = np.linalg.norm(pts[:, :2], axis=1) < max_range
        T = poses[k]
        world = pts[keep, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
        row, col = to_pix(world[:, :2])
        inside = (row >= 0) & (row < size) & (col >= 0) & (col < size)
        mov = np.zeros(world.shape[0], dtype=bool)
        raw = None
        if labels is not None:
            raw = labels(i)[keep]
            mov = is_moving(raw)
        st = inside & ~mov
        np.add.at(count, (row[st], col[st]), 1.0)
        m = inside & mov
        if raw is not None and m.any():  # (without labels nothing is moving)
            n_moving += int(m.sum())
            sem = raw[m] & 0xFFFF
            rgb = np.array([MOVING_CLASS_RGB.get(int(s), tuple(MOVING_RGB)) for s in sem], dtype=np.uint8)
            moving_rgb[row[m], col[m]] = rgb
            moving_hit[row[m], col[m]] = True
    grey = np.zeros((size, size), dtype=np.float64)
    if count.max() > 0:
        grey = np.log1p(count) / np.log1p(np.percentile(count[count > 0], 99))
    base = (40 + 200 * np.clip(grey, 0, 1)) * (count > 0)
    img = np.repeat(base[..., None], 3, axis=2).astype(np.uint8)
    img[moving_hit] = moving_rgb[moving_hit]
    out = Image.fromarray(img, "RGB")
    draw = ImageDraw.Draw(out)
    r, c = to_pix(path)
    draw.line(list(zip(c.tolist(), r.tolist(), strict=True)), fill=(255, 220, 0), width=2)
    draw.ellipse((c[0] - 4, r[0] - 4, c[0] + 4, r[0] + 4), outline=(255, 220, 0), width=2)
    title = f"{store.root.name}: {len(frames)} scans, {extent:.0f} m across, {n_moving:,} moving points ({label_name})"
    draw.rectangle((0, 0, size, 16), fill=(24, 24, 24))
    draw.text((4, 2), title, fill=(235, 235, 235))
    if labels is not None:
        y = size - 16
        for name, raw_class in (("moving car", 252), ("moving cyclist", 253), ("moving person", 254)):
            draw.rectangle((6, y + 3, 16, y + 13), fill=MOVING_CLASS_RGB[raw_class])
            draw.text((20, y + 2), name, fill=(235, 235, 235))
            y -= 16
        draw.text((6, y + 2), "yellow: ego path, grey: static points", fill=(235, 235, 235))
    return out
