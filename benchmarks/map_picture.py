"""The README's picture of a raw map beside the cleaned one: the same store's scans accumulated with every point
(left) and with the points labelled moving left out (right, removed points in red), as bird's-eye views.

    sgmos-tools simulate out/sim --frames 20 --sensor hdl64-512 --format mcap
    sgmos-tools run out/sim/sim.mcap --out out/run --sensor hdl64-512
    python benchmarks/map_picture.py out/run/store --out docs/img/map-raw-vs-clean.png
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("store", type=Path, help="a store with predictions (after `segment` or `run`)")
    ap.add_argument("--out", type=Path, default=Path("docs/img/map-raw-vs-clean.png"))
    ap.add_argument("--size", type=int, default=640, help="side of each view in pixels")
    ap.add_argument("--voxel", type=float, default=0.1)
    ap.add_argument("--dilate", type=float, default=0.3)
    a = ap.parse_args()
    from PIL import Image, ImageDraw

    from sgmos_tools.mapping.cloud_io import read_cloud
    from sgmos_tools.mapping.preview import render_birdseye
    from sgmos_tools.pipelines.build_map import build_map

    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw.ply"
        clean, gone = Path(tmp) / "clean.ply", Path(tmp) / "gone.ply"
        build_map(a.store, raw, drop_moving=False, voxel=a.voxel)
        r = build_map(a.store, clean, voxel=a.voxel, dilate=a.dilate, dynamic_out=gone)
        raw_xyz, _ = read_cloud(raw)
        clean_xyz, _ = read_cloud(clean)
        gone_xyz, _ = read_cloud(gone)
    left = render_birdseye(raw_xyz, size=a.size)
    right = render_birdseye(clean_xyz, gone_xyz, size=a.size)
    h = max(left.shape[0], right.shape[0])
    pad = np.zeros((h, 12, 3), np.uint8)
    fit = [np.pad(im, ((0, h - im.shape[0]), (0, 0), (0, 0))) for im in (left, right)]
    img = Image.fromarray(np.concatenate([fit[0], pad, fit[1]], axis=1))
    draw = ImageDraw.Draw(img)
    draw.text((10, 8), f"raw: every point ({raw_xyz.shape[0]:,} voxels)", fill=(255, 255, 255))
    draw.text((left.shape[1] + 22, 8), f"cleaned: {r.map_points:,} voxels, removed in red", fill=(255, 255, 255))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    img.save(a.out, optimize=True)
    print(f"wrote {a.out} ({a.out.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
