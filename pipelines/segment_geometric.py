"""segment --method geometric: model-free moving-point labels for every scan of a store (resumable).

Writes ``NNNNNN.label`` (9 static / 251 moving, original point order) and ``NNNNNN.prob.npy`` (moving probability)
through `sgmos_tools.io.predictions`, into the store's ``predictions/`` unless told otherwise. A rerun with the same
parameters skips finished scans; other parameters are refused unless ``force``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.detect import GeometricDetector, GeometricParams
from sgmos_tools.io.predictions import is_predicted, prepare_predictions_dir, read_prediction, write_prediction
from sgmos_tools.labels import PRED_MOVING
from sgmos_tools.store import SequenceStore, open_store

from .progress import NullProgress, Progress

try:  # the TRAIN helper's result type, shared by both segmentation methods
    from .segment import SegmentResult
except ImportError:  # pragma: no cover - only before pipelines/segment.py exists

    @dataclass
    class SegmentResult:  # type: ignore[no-redef]
        scans: int
        moving_points: int
        total_points: int
        skipped: int
        seconds: float
        out_dir: Path


METHOD = "geometric"
# bumped whenever the detector's rules change, so that a resumed run never mixes old and new labels
DETECTOR_VERSION = 5


def geometric_meta(store: SequenceStore, params: GeometricParams) -> dict[str, Any]:
    """What decides the predictions' content: method, parameters, and the store's content digest."""
    return {
        "method": METHOD,
        "detector_version": DETECTOR_VERSION,
        "params": params.to_dict(),
        "store_digest": store.manifest.get("params_digest"),
        "poses_source": store.manifest.get("poses_source"),
        "scans": len(store),
    }


def segment_geometric(
    store: SequenceStore | str | Path,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    progress: Progress | None = None,
    **params: Any,
) -> SegmentResult:
    """Label every scan of ``store`` moving/static with the visibility test; ``params`` override GeometricParams."""
    progress = progress or NullProgress()
    t0 = time.perf_counter()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    gp = GeometricParams.from_kwargs(**params)
    out = Path(out_dir) if out_dir is not None else store.predictions_dir
    prepare_predictions_dir(out, geometric_meta(store, gp), force=force)
    detector = GeometricDetector(store, gp)
    moving = total = skipped = 0
    with progress.task("segment (geometric)", total=len(store)) as bar:
        for t, name in enumerate(store.names):
            n = store.num_points(t)
            if is_predicted(out, name):
                moving += int(np.count_nonzero(read_prediction(out, name, expected=n) == PRED_MOVING))
                skipped += 1
            else:
                det = detector.detect(t)
                write_prediction(out, name, det.mos, det.prob)
                moving += int(np.count_nonzero(det.moving))
            total += n
            bar.advance()
    return SegmentResult(
        scans=len(store),
        moving_points=moving,
        total_points=total,
        skipped=skipped,
        seconds=time.perf_counter() - t0,
        out_dir=out,
    )
