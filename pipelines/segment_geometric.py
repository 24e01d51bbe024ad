"""segment --method geometric: model-free moving-point labels for every scan of a store (resumable).

Writes ``NNNNNN.label`` (9 static / 251 moving, original point order) and ``NNNNNN.prob.npy`` (moving probability)
through `sgmos_tools.store.predictions`, into the store's ``predictions/`` unless told otherwise. A rerun with the same
parameters skips finished scans; other parameters are refused unless ``force``.
"""

from __future__ import annotations

import itertools
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.detect import GeometricDetector, GeometricParams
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

from .executor import Executor, SerialExecutor, Task, chunks, default_chunk, fault_point
from .progress import NullProgress, Progress
from .segment_result import SegmentResult

METHOD = "geometric"
# bumped whenever the detector's rules change, so that a resumed run never mixes old and new labels
DETECTOR_VERSION = 7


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


def label_scans(
    store: SequenceStore | str | Path,
    out: str | Path,
    params: dict[str, Any],
    scans: range | None = None,
    progress: Progress | None = None,
) -> tuple[int, int, int]:
    """The task: label scans ``scans`` (default all) of ``store`` into ``out`` (prepared already); the neighbours
    outside the range are read as evidence, never written. Returns (moving points, points, scans skipped)."""
    progress = progress or NullProgress()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    out = Path(out)
    scans = range(len(store)) if scans is None else scans
    gp = GeometricParams.from_kwargs(**params)
    todo = [t for t in scans if not is_predicted(out, store.names[t])]
    # a lane killed while writing (a lost worker, a retried task) leaves a temporary; these scans are ours
    discard_partial_predictions(out, (store.names[t] for t in todo))
    lanes = max(1, min(numba_threads(), len(todo)))
    # the range images of every scan within +-far of the lanes' scans are reused by the next ones: keep them all
    detector = GeometricDetector(store, gp, cache=2 * max(gp.far, gp.near) + 2 + lanes)
    done_before = set(scans) - set(todo)
    moving, _ = predicted_counts(out, store, sorted(done_before))
    total = sum(store.num_points(t) for t in scans)

    def label(t: int) -> int:
        """Test, vote, grow and write scan t; its moving points."""
        det = detector.detect(t)
        name = store.names[t]
        write_prediction(out, name, det.mos, det.prob)
        fault_point(f"labelled {store.root.name} {name}")
        return int(np.count_nonzero(det.moving))

    with progress.task("segment (geometric)", total=len(scans)) as bar:
        bar.advance(len(done_before))
        rest = iter(todo)
        # the first scan on all cores: it compiles the kernels and tells which threading layer numba runs
        for t in itertools.islice(rest, 1):
            moving += label(t)
            bar.advance()
        if lanes > 1 and overlap_safe():
            # one scan per core, each on one numba thread: no core waits at the end of a parallel loop for the
            # other, and each scan's labels depend on its own inputs only (pairs refine the same way from either)
            with ThreadPoolExecutor(lanes, initializer=one_thread) as pool:
                running = {pool.submit(label, t) for t in itertools.islice(rest, lanes)}
                while running:
                    done, running = wait(running, return_when=FIRST_COMPLETED)
                    for f in done:
                        moving += f.result()  # raises what the lane raised
                        bar.advance()
                        running |= {pool.submit(label, t) for t in itertools.islice(rest, 1)}
        for t in rest:  # one lane, or a threading layer that takes one parallel launch at a time
            moving += label(t)
            bar.advance()
    return moving, total, len(done_before)


def numba_threads() -> int:
    """How many threads numba's parallel kernels use in this thread (the cores it was given)."""
    import numba

    return int(numba.get_num_threads())


def one_thread() -> None:
    """Run this thread's numba parallel kernels on one thread (numba's setting is per thread)."""
    import numba

    numba.set_num_threads(1)


def overlap_safe() -> bool:
    """Whether numba's threading layer takes parallel kernels launched from several threads at once (OpenMP and
    TBB do; the workqueue fallback aborts the process), known once a parallel kernel has run."""
    import numba

    try:
        return numba.threading_layer() in ("omp", "tbb")
    except ValueError:  # no parallel kernel has run yet
        return False


def geometric_tasks(
    store: SequenceStore, out_dir: str | Path | None, *, force: bool, chunk: int | None, **params: Any
) -> tuple[Path, list[Task]]:
    """Prepare the predictions folder (here, once) and cut the sequence into tasks of ``chunk`` scans."""
    gp = GeometricParams.from_kwargs(**params)
    out = Path(out_dir) if out_dir is not None else store.predictions_dir
    prepare_predictions_dir(out, geometric_meta(store, gp), force=force, store=store)
    tasks = [
        Task(f"segment {store.root.name} {r.start}:{r.stop}", label_scans, (store.root, out, params, r))
        for r in chunks(len(store), chunk)
    ]
    return out, tasks


def segment_geometric(
    store: SequenceStore | str | Path,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    progress: Progress | None = None,
    executor: Executor | None = None,
    chunk: int | None = None,
    **params: Any,
) -> SegmentResult:
    """Label every scan of ``store`` moving/static with the visibility test; ``params`` override GeometricParams.

    The scans go to ``executor`` (default: this process) in tasks of ``chunk`` scans.
    """
    progress = progress or NullProgress()
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    with store_lock(writes_into(store.root, out_dir), "segment"):  # one writer at a time (readers are never blocked)
        out, tasks = geometric_tasks(store, out_dir, force=force, chunk=default_chunk(executor, chunk), **params)
        counts = executor.map(tasks, "segment (geometric)", progress)
        compact_records(out)
    return SegmentResult(
        scans=len(store),
        moving_points=sum(c[0] for c in counts),
        total_points=sum(c[1] for c in counts),
        skipped=sum(c[2] for c in counts),
        seconds=time.perf_counter() - t0,
        out_dir=out,
        repaired=take_repairs(out),
    )
