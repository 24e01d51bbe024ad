"""segment --method geometric: model-free moving-point labels for every scan of a store (resumable).

Writes ``NNNNNN.label`` (9 static / 251 moving, original point order) and ``NNNNNN.prob.npy`` (moving probability)
through `sgmos_tools.io.predictions`, into the store's ``predictions/`` unless told otherwise. A rerun with the same
parameters skips finished scans; other parameters are refused unless ``force``.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.detect import GeometricDetector, GeometricParams
from sgmos_tools.detect.detector import Evidence
from sgmos_tools.io.predictions import is_predicted, prepare_predictions_dir, read_prediction, write_prediction
from sgmos_tools.labels import PRED_MOVING
from sgmos_tools.store import SequenceStore, open_store

from .executor import Executor, SerialExecutor, Task, chunks, default_chunk, fault_point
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
    detector = GeometricDetector(store, GeometricParams.from_kwargs(**params))
    moving = total = skipped = 0
    todo = [t for t in scans if not is_predicted(out, store.names[t])]
    to_label = set(todo)

    def finish(ev: Evidence) -> int:
        """Vote, grow and write one scan; its moving points."""
        det = detector.decide(ev)
        name = store.names[ev.t]
        write_prediction(out, name, det.mos, det.prob)
        fault_point(f"labelled {store.root.name} {name}")
        return int(np.count_nonzero(det.moving))

    # three stages overlap on two cores: one thread reads the next scan and refines its pose pairs (`prepare`)
    # and one finishes the last scan (`decide`, its radius searches on one numba thread beside the test, which
    # holds the cores) while this scan's parallel test runs; each scan's result depends on its own inputs only,
    # and the writes keep scan order
    with progress.task("segment (geometric)", total=len(scans)) as bar, ThreadPoolExecutor(1) as ahead, \
            ThreadPoolExecutor(1, initializer=one_thread) as behind:  # fmt: skip
        pending = iter(todo[1:])
        prepared: Future | None = None
        finishing: Future | None = None
        for t in scans:
            n = store.num_points(t)
            if t not in to_label:
                moving += int(np.count_nonzero(read_prediction(out, store.names[t], expected=n) == PRED_MOVING))
                skipped += 1
                bar.advance()
            else:
                if prepared is not None:
                    prepared.result()  # raises what the thread raised
                nxt = next(pending, None)
                prepared = None if nxt is None else ahead.submit(detector.prepare, nxt)
                ev = detector.evidence(t)
                if finishing is not None:
                    moving += finishing.result()
                    bar.advance()
                if overlap_safe():
                    finishing = behind.submit(finish, ev)
                else:
                    finishing = None
                    moving += finish(ev)
                    bar.advance()
            total += n
        if finishing is not None:
            moving += finishing.result()
            bar.advance()
    return moving, total, skipped


def one_thread() -> None:
    """Run this thread's numba parallel kernels on one thread (numba's setting is per thread)."""
    import numba

    numba.set_num_threads(1)


def overlap_safe() -> bool:
    """Whether numba's threading layer takes parallel kernels launched from two threads at once (OpenMP and TBB
    do; the workqueue fallback aborts the process), known once a parallel kernel has run."""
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
    prepare_predictions_dir(out, geometric_meta(store, gp), force=force)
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
    out, tasks = geometric_tasks(store, out_dir, force=force, chunk=default_chunk(executor, chunk), **params)
    counts = executor.map(tasks, "segment (geometric)", progress)
    return SegmentResult(
        scans=len(store),
        moving_points=sum(c[0] for c in counts),
        total_points=sum(c[1] for c in counts),
        skipped=sum(c[2] for c in counts),
        seconds=time.perf_counter() - t0,
        out_dir=out,
    )
