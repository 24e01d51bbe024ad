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
