"""Per-scan MOS predictions in SemanticKITTI format (uint32 per point: 9 static, 251 moving).

A predictions folder carries ``meta.json`` (method, parameters) so that a resumed `segment` never mixes scans
predicted with different settings; each ``NNNNNN.label`` is written atomically, so its presence means done.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreError
from ..io.atomic import atomic_save_npy, atomic_write_text, discard_partial
from ..io.kitti import read_label, write_label
from ..labels import MOS_MOVING, PRED_MOVING, PRED_STATIC

META = "meta.json"


def prepare_predictions_dir(out: Path, params: dict[str, Any], *, force: bool = False) -> bool:
    """Create ``out`` for predictions made with ``params``; True when resuming a run with the same params.

    A folder holding predictions made with other parameters is refused unless ``force`` (which clears it).
    """
    out = Path(out)
    meta_path = out / META
    clean = json.loads(json.dumps(params, default=str))
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text())
        except json.JSONDecodeError:
            old = None
        if old == clean:
            return True
        if not force:
            raise StoreError(out, "holds predictions made with other settings; use --force or another --out")
    if force and out.is_dir():
        for f in out.glob("*.label"):
            f.unlink()
        for f in out.glob("*.prob.npy"):
            f.unlink()
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(meta_path, json.dumps(clean, indent=1) + "\n")
    return False


def prediction_path(out: Path, name: str) -> Path:
    return Path(out) / f"{name}.label"


def is_predicted(out: Path, name: str) -> bool:
    return prediction_path(out, name).is_file()


def discard_partial_predictions(out: Path, names: Iterable[str]) -> int:
    """Remove what a task killed while writing left of the predictions of scans ``names`` (their temporaries),
    before a resumed task writes them again; the number removed."""
    return discard_partial(out, (f"{n}{ext}" for n in names for ext in (".label", ".prob.npy")))


def write_prediction(out: Path, name: str, mos: np.ndarray, moving_prob: np.ndarray | None = None) -> None:
    """Write MOS classes (0/1/2) of every point as 9 static / 251 moving; optionally the moving probability."""
    raw = np.where(np.asarray(mos) == MOS_MOVING, PRED_MOVING, PRED_STATIC).astype(np.uint32)
    if moving_prob is not None:
        atomic_save_npy(Path(out) / f"{name}.prob.npy", np.asarray(moving_prob, dtype=np.float16))
    write_label(prediction_path(out, name), raw)


def read_prediction(out: Path, name: str, expected: int | None = None) -> np.ndarray:
    """Raw predicted labels (uint32) of one scan."""
    return read_label(prediction_path(out, name), expected=expected)


def read_meta(out: Path) -> dict[str, Any] | None:
    p = Path(out) / META
    return json.loads(p.read_text()) if p.is_file() else None
