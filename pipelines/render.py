"""render: PNG pictures of a store (a scan's range image and labels, or a bird's-eye view of the sequence)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from sgmos_tools.errors import ConfigError
from sgmos_tools.frame_ranges import parse_slice
from sgmos_tools.io.atomic import atomic_write_bytes
from sgmos_tools.store import open_store
from sgmos_tools.viz import bev_picture, label_source, range_image_picture


def _save(img: Any, out: Path) -> int:
    buf = io.BytesIO()
    # a 64-colour palette keeps pictures small (a few hundred KiB at most) and loses nothing visible here
    img.quantize(colors=64, method=0, dither=0).save(buf, format="PNG", optimize=True)
    atomic_write_bytes(out, buf.getvalue())
    return len(buf.getvalue())


def render(
    store_path: str | Path,
    out: str | Path,
    *,
    frame: int | None = None,
    bev: bool = False,
    labels: str = "auto",
    frames: str | None = None,
    step: int = 1,
    width: int = 1024,
    size: int = 900,
) -> dict[str, Any]:
    """Write ``out`` (PNG): scan ``frame``'s range image (default scan 0), or with ``bev`` the bird's-eye view of
    scans ``frames`` (A:B, every ``step``-th). Returns what was drawn."""
    store = open_store(store_path)
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out must name a .png file, got {out}")
    if step < 1 or width < 16 or size < 64:
        raise ConfigError("--step must be >= 1, --width >= 16 and --size >= 64")
    if bev:
        idx = list(range(len(store)))[parse_slice(frames) or slice(None)][::step]
        if not idx:
            raise ConfigError(f"--frames {frames} selects no scans of {len(store)}")
        name, fn = label_source(store, labels, idx[0])
        img = bev_picture(store, idx, labels=fn, label_name=name, size=size)
        drawn = {"kind": "bev", "scans": len(idx)}
    else:
        i = 0 if frame is None else frame
        if not -len(store) <= i < len(store):
            raise ConfigError(f"--frame {i} is out of range: the store has {len(store)} scans")
        i %= len(store)
        name, fn = label_source(store, labels, i)
        img = range_image_picture(store, i, labels=fn, label_name=name, width=width)
        drawn = {"kind": "frame", "scan": store.names[i]}
    nbytes = _save(img, out)
    return {**drawn, "labels": name, "out": str(out), "bytes": nbytes, "size": list(img.size)}
