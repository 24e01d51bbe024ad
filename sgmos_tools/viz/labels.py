"""Which per-point labels a picture shows: ground truth, predictions, any predictions folder, or none."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import ConfigError, StoreError
from ..store.predictions import prediction_path, read_prediction
from ..store.reader import SequenceStore

LabelFn = Callable[[int], np.ndarray]


def label_source(store: SequenceStore, labels: str | Path, frame: int | None = None) -> tuple[str, LabelFn | None]:
    """(description, i -> raw uint32 labels) for ``labels``: 'auto', 'ground-truth', 'predictions', 'none' or a
    predictions folder. 'auto' takes the store's predictions when they cover ``frame`` (or scan 0), else ground
    truth when the store has it, else nothing."""
    key = str(labels)
    if key == "none":
        return "none", None
    if key == "auto":
        probe = store.names[frame if frame is not None else 0]
        if prediction_path(store.predictions_dir, probe).is_file():
            return label_source(store, store.predictions_dir)
        return label_source(store, "ground-truth") if store.has_labels else ("none", None)
    if key == "ground-truth":
        if not store.has_labels:
            raise StoreError(store.root, "has no ground-truth labels (the source had none); use --labels none")
        return "ground truth", store.labels  # type: ignore[return-value]
    folder = store.predictions_dir if key == "predictions" else Path(key)
    if not folder.is_dir():
        raise ConfigError(f"--labels: no predictions folder {folder} (run `sgmos-tools segment` first)")

    def read(i: int) -> np.ndarray:
        return read_prediction(folder, store.names[i], expected=store.num_points(i))

    return f"predictions ({folder.name})", read


def is_moving(raw: np.ndarray) -> np.ndarray:
    sem = np.asarray(raw, dtype=np.uint32) & 0xFFFF
    return (sem >= 251) & (sem <= 259)
