"""segment --method dufomap: DUFOMap's moving-point labels for every scan of a store (resumable), for comparison.

DUFOMap (`sgmos_tools.peers.dufomap`) reads the store's own points (deskewed when the store is) and poses, and
the labels go where the other methods' go: ``NNNNNN.label`` (9 static / 251 moving, original point order) through
`sgmos_tools.store.predictions`, into the store's ``predictions/`` unless told otherwise, so build-map, evaluate,
evaluate-map, export and render read them unchanged. No ``.prob.npy``: DUFOMap's answer is binary. A rerun with
the same settings skips finished scans (it still integrates the whole sequence, which any scan's label needs);
other settings are refused unless ``force``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.labels import MOS_MOVING, MOS_STATIC
from sgmos_tools.peers.dufomap import DufomapLabeller, DufomapParams, dufomap_version, load_dufomap
from sgmos_tools.store import SequenceStore, open_store
from sgmos_tools.store.lock import store_lock, writes_into
from sgmos_tools.store.predictions import (
    compact_records,
    discard_partial_predictions,
    is_predicted,
    predicted_counts,
    prepare_predictions_dir,
    take_repairs,
    write_prediction,
)

from .executor import Executor, SerialExecutor, Task, fault_point
from .progress import NullProgress, Progress
from .segment_result import SegmentResult

METHOD = "dufomap"
# bumped whenever what the adapter hands DUFOMap changes (points, window, frame), so a resume never mixes labels
ADAPTER_VERSION = 1


def dufomap_meta(store: SequenceStore, params: DufomapParams) -> dict[str, Any]:
    """What decides the predictions' content: method, DUFOMap's version and settings, the store's content."""
    return {
        "method": METHOD,
        "adapter_version": ADAPTER_VERSION,
        "dufomap_version": dufomap_version(),
        "params": params.to_dict(),
        "store_digest": store.manifest.get("params_digest"),
        "poses_source": store.manifest.get("poses_source"),
        "scans": len(store),
    }


def label_store(
    store: SequenceStore | str | Path,
    out: str | Path,
    params: dict[str, Any],
    threads: int = 0,
    progress: Progress | None = None,
) -> tuple[int, int, int]:
    """The task: integrate every scan of ``store`` into one DUFOMap, then label the scans ``out`` (prepared
    already) lacks. Returns (moving points, points, scans skipped)."""
    progress = progress or NullProgress()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    out = Path(out)
    dp = DufomapParams.from_kwargs(**params)
    todo = [t for t in range(len(store)) if not is_predicted(out, store.names[t])]
    discard_partial_predictions(out, (store.names[t] for t in todo))  # left by a killed try of this task
    pending = set(todo)
    moving, total = predicted_counts(out, store, (t for t in range(len(store)) if t not in pending))
    if not todo:
        return moving, total, len(store)
    labeller = DufomapLabeller(dp, threads=threads)
    with progress.task("segment (dufomap: integrate)", total=len(store)) as bar:
        for t in range(len(store)):
            labeller.integrate(store.points(t)[:, :3], store.pose(t))
            bar.advance()
    labeller.finish()
    with progress.task("segment (dufomap: label)", total=len(todo)) as bar:
        for t in todo:
            mask = labeller.moving(store.points(t)[:, :3], store.pose(t))
            write_prediction(out, store.names[t], np.where(mask, MOS_MOVING, MOS_STATIC))
            fault_point(f"labelled {store.root.name} {store.names[t]}")
            moving += int(np.count_nonzero(mask))
            total += mask.size
            bar.advance()
    return moving, total, len(store) - len(todo)


def dufomap_tasks(
    store: SequenceStore, out_dir: str | Path | None, *, force: bool, threads: int = 0, **params: Any
) -> tuple[Path, list[Task]]:
    """Prepare the predictions folder (here, once); one task for the whole store, since DUFOMap labels a scan
    only after integrating all of them (``--chunk`` does not split it)."""
    dp = DufomapParams.from_kwargs(**params)
    out = Path(out_dir) if out_dir is not None else store.predictions_dir
    prepare_predictions_dir(out, dufomap_meta(store, dp), force=force)
    return out, [Task(f"segment {store.root.name} 0:{len(store)}", label_store, (store.root, out, params, threads))]


def segment_dufomap(
    store: SequenceStore | str | Path,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    progress: Progress | None = None,
    executor: Executor | None = None,
    threads: int = 0,
    **params: Any,
) -> SegmentResult:
    """Label every scan of ``store`` moving/static with DUFOMap; ``params`` override DufomapParams (the paper's
    settings), ``threads`` DUFOMap's threads (0: every core)."""
    load_dufomap()  # a missing extra is told before anything is read
    progress = progress or NullProgress()
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    with store_lock(writes_into(store.root, out_dir), "segment"):  # one writer at a time (readers are never blocked)
        out, tasks = dufomap_tasks(store, out_dir, force=force, threads=threads, **params)
        ((moving, total, skipped),) = executor.map(tasks, "segment (dufomap)", progress)
        compact_records(out)  # the digest journal one sorted line a file, as the other methods leave it
    return SegmentResult(len(store), moving, total, skipped, time.perf_counter() - t0, out, take_repairs(out))
