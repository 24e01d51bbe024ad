"""A store's manifest.json: its format and version, the digest of the parameters that made it, updates."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from ..errors import StoreError
from ..io.atomic import atomic_write_text

STORE_FORMAT = "sgmos-store"
STORE_VERSION = 1
MANIFEST = "manifest.json"


def scan_name(i: int) -> str:
    return f"{i:06d}"


def params_digest(params: dict[str, Any]) -> str:
    """A stable hash of the parameters that decide a store's content."""
    return hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:16]


def read_manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    if not path.is_file():
        raise StoreError(root, "not a sequence store (no manifest.json); run `sgmos-tools preprocess` first")
    try:
        m = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise StoreError(path, f"corrupt manifest: {e}") from None
    if not isinstance(m, dict) or m.get("format") != STORE_FORMAT:
        raise StoreError(path, "not a sgmos-tools store manifest")
    if m.get("version") != STORE_VERSION:
        raise StoreError(path, f"store format version {m.get('version')} is not supported (this is {STORE_VERSION})")
    return m


def update_manifest(root: str | Path, **keys: Any) -> None:
    """Set top-level keys of a store's manifest (atomically), e.g. the residual cache entry of a later pass."""
    m = read_manifest(Path(root))
    m.update(keys)
    atomic_write_text(Path(root) / MANIFEST, json.dumps(m, indent=1, default=str) + "\n")


def manifest_problems(m: dict[str, Any]) -> list[str]:
    """What makes a complete store's manifest unusable (fields missing or of the wrong type); [] when sound."""
    from ..errors import SgmosError
    from ..sensors.model import Sensor

    out = []
    try:
        Sensor.from_dict(m["sensor"])
    except KeyError:
        out.append("has no 'sensor'")
    except (TypeError, ValueError, AttributeError, SgmosError) as e:
        out.append(f"has an unusable 'sensor' ({e})")
    scans = m.get("scans")
    if not isinstance(scans, list):
        out.append("has no 'scans' list" if scans is None else "has a 'scans' that is not a list")
    else:
        for i, s in enumerate(scans):
            ok = isinstance(s, dict) and isinstance(s.get("name"), str) and s["name"] and "/" not in s["name"]
            pts = s.get("points") if isinstance(s, dict) else None
            if not ok or not isinstance(pts, int) or isinstance(pts, bool) or pts < 0:
                out.append(f"has a malformed entry {i} in 'scans' (needs a name and a point count)")
                break
    for key in ("has_labels", "has_point_times", "complete"):
        if key in m and not isinstance(m[key], bool):
            out.append(f"has a '{key}' that is not true/false")
    if not isinstance(m.get("params", {}), dict):
        out.append("has a 'params' that is not an object")
    ref = m.get("points_ref")
    if ref is not None and not isinstance(ref, str):
        out.append("has a 'points_ref' that is not a path")
    for key in ("stats", "residuals", "digests"):
        if m.get(key) is not None and not isinstance(m[key], dict):
            out.append(f"has a '{key}' that is not an object")
    return out
