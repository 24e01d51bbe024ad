"""Which points of a store's scans are moving: from the ground truth, the store's predictions or any predictions
folder (SemanticKITTI raw labels: semantic 251..259 = moving), and, for --movable-only, their semantic classes."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import ConfigError, InputError, StoreError
from ..labels import MOVABLE_RAW, PRED_MOVING, PRED_STATIC, is_moving_raw, semantic_of
from .predictions import read_prediction
from .reader import SequenceStore

GROUND_TRUTH, PREDICTIONS, AUTO, NONE = "ground-truth", "predictions", "auto", "none"
_MOVABLE_LUT = np.zeros(1 << 16, dtype=bool)
_MOVABLE_LUT[list(MOVABLE_RAW)] = True
_MOS_ONLY = np.zeros(1 << 16, dtype=bool)  # values that carry no semantics: unlabeled, 9 static, 251 moving
_MOS_ONLY[[0, PRED_STATIC, PRED_MOVING]] = True


class ScanLabels:
    """Raw labels of every scan of ``store`` from one source: 'ground-truth', 'predictions' or a folder.

    ``keywords``: the other values the option naming it accepts ('auto', 'none'), listed in the error messages.
    """

    def __init__(
        self, store: SequenceStore, source: str | Path, *, what: str = "--labels", keywords: Sequence[str] = ()
    ) -> None:
        self.store = store
        text = str(source)
        if text == GROUND_TRUTH:
            if not store.has_labels:
                others = _choices([PREDICTIONS, "a folder of .label files", *(k for k in keywords if k == NONE)])
                raise StoreError(store.root, f"has no ground-truth labels (its source had none); use {what} {others}")
            self.kind, self.folder = GROUND_TRUTH, store.root / "labels"
        elif text == PREDICTIONS:
            self.kind, self.folder = PREDICTIONS, store.predictions_dir
            if not self.folder.is_dir():
                raise InputError(self.folder, "no predictions; run `sgmos-tools segment STORE` first")
        else:
            folder = Path(text)
            if not folder.is_dir():
                named = _choices(
                    [*(repr(k) for k in (PREDICTIONS, GROUND_TRUTH, *keywords)), "a folder of .label files"]
                )
                raise ConfigError(f"{what} must be {named}; {text!r} is none of these (no such folder)")
            self.kind, self.folder = "folder", folder

    def describe(self) -> str:
        """'ground-truth', 'predictions' or the folder, as reports print the source."""
        return self.kind if self.kind != "folder" else str(self.folder)

    def path(self, i: int) -> Path:
        return self.folder / f"{self.store.names[i]}.label"

    def check(self, frames: Sequence[int]) -> None:
        """Fail before any work when a scan of ``frames`` has no label file (no half-built map)."""
        missing = [i for i in frames if not self.path(i).is_file()]
        if missing:
            more = f" (and {len(missing) - 1} more scans)" if len(missing) > 1 else ""
            hint = "; run `sgmos-tools segment` first" if self.kind == PREDICTIONS else ""
            raise InputError(self.path(missing[0]), f"label file not found{more}{hint}")

    def raw(self, i: int) -> np.ndarray:
        """Raw labels of scan i, read through the checked readers (a damaged file: one line with its rebuild)."""
        if self.kind == GROUND_TRUTH and self.store.has_labels:
            labels = self.store.labels(i)
            assert labels is not None
            return labels
        return read_prediction(self.folder, self.store.names[i], expected=self.store.num_points(i))


def resolve_labels(
    store: SequenceStore,
    value: str | Path,
    *,
    what: str = "--labels",
    keywords: Sequence[str] = (),
    frame: int | None = None,
) -> ScanLabels | None:
    """The labels ``value`` names for ``store``: every command's --labels goes through here.

    Always accepted: 'predictions' (the store's own), 'ground-truth', or a folder of .label files. ``keywords``
    adds what a command also takes: 'none' (no labels: None) and 'auto', which picks the store's predictions when
    their folder exists (with ``frame``: when it holds that scan's file), else the ground truth, else None with
    'none' among the keywords and an error without. A keyword not given here is read as a folder name.
    """
    text = str(value)
    if text == NONE and NONE in keywords:
        return None
    if text == AUTO and AUTO in keywords:
        preds = store.predictions_dir
        if preds.is_dir() if frame is None else (preds / f"{store.names[frame]}.label").is_file():
            text = PREDICTIONS
        elif store.has_labels:
            text = GROUND_TRUTH
        elif NONE in keywords:
            return None
        else:
            raise InputError(store.root, "has neither predictions nor ground truth; run `sgmos-tools segment` first")
    return ScanLabels(store, text, what=what, keywords=keywords)


def _choices(items: Sequence[str]) -> str:
    """'a, b or c'."""
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} or {items[-1]}"


def moving_mask(raw: np.ndarray) -> np.ndarray:
    """Points labelled moving (semantic 251..259)."""
    return is_moving_raw(raw)


def has_semantics(raw: np.ndarray) -> bool:
    """True when the labels name semantic classes, not only unlabeled / 9 static / 251 moving."""
    return bool(raw.size) and not bool(_MOS_ONLY[semantic_of(raw)].all())


def movable_mask(raw: np.ndarray) -> np.ndarray:
    """Points whose semantic class can move (labels.MOVABLE_RAW: vehicles, people, riders, moving classes)."""
    return _MOVABLE_LUT[semantic_of(raw)]
