"""segment: per-point moving / static labels for every scan of a store, by the SG-MOS network, the geometric
method or the DUFOMap peer, as SemanticKITTI .label files (9 static, 251 moving, original point order); resumable.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.errors import CheckpointError, ConfigError
from sgmos_tools.labels import MOS_MOVING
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

from .executor import Executor, SerialExecutor, Task, default_chunk
from .progress import NullProgress, Progress
from .segment_result import SegmentResult

METHOD_NETWORK = "network"
METHOD_GEOMETRIC = "geometric"
METHOD_DUFOMAP = "dufomap"  # the peer (pipelines/segment_dufomap.py), for comparison


def network_meta(store: SequenceStore, meta: dict[str, Any], digest: str) -> dict[str, Any]:
    """What decides a network prediction: the checkpoint's content and the store's."""
    return {
        "method": METHOD_NETWORK,
        "checkpoint_sha256": digest,
        "config": meta.get("config"),
        "store_digest": store.manifest.get("params_digest"),
        "poses_source": store.manifest.get("poses_source"),
        "scans": len(store),
    }


def _check_sensor(store: SequenceStore, model: Any, model_path: Path) -> None:
    s, m = store.sensor, model.sensor
    if (s.H, s.W) != (m.H, m.W):
        raise CheckpointError(
            model_path, f"network is for {m.H}x{m.W} range images, the store holds {s.H}x{s.W} ({s.name})"
        )
    if s.projection != m.projection:
        raise CheckpointError(
            model_path, f"network is for {m.projection!r} range images, the store holds {s.projection!r} ({s.name})"
        )
    if (s.fov_up, s.fov_down) != (m.fov_up, m.fov_down):
        raise CheckpointError(
            model_path,
            f"network's sensor field of view {m.fov_down}..{m.fov_up} differs from the store's "
            f"{s.fov_down}..{s.fov_up}",
        )


def network_tasks(
    store: SequenceStore,
    out_dir: str | Path | None,
    *,
    model_path: str | Path,
    device: str = "auto",
    batch: int = 4,
    workers: int = 0,
    force: bool = False,
    save_prob: bool = False,
    chunk: int | None = None,
    refine_poses: bool = True,
) -> tuple[Path, list[int], list[Task]]:
    """Check the checkpoint against the store and prepare the predictions folder (here, once); then one GPU task
    per ``chunk`` scans still to predict. Returns (folder, scans already done, tasks). ``refine_poses``: the
    network compares the scans through poses refined per pair (`detect.pairs`), as the geometric method does."""
    from sgmos_tools.models.checkpoint import file_sha256, load_checkpoint
    from sgmos_tools.training.demo import resolve_model

    if batch < 1:
        raise ConfigError("--batch must be at least 1")
    model_path = resolve_model(model_path)
    model, meta = load_checkpoint(model_path, device="cpu")
    _check_sensor(store, model, model_path)
    out = Path(out_dir) if out_dir is not None else store.predictions_dir
    params = network_meta(store, meta, file_sha256(model_path))
    params["save_prob"] = bool(save_prob)
    params["refine_poses"] = bool(refine_poses)
    prepare_predictions_dir(out, params, force=force, store=store)
    todo = [t for t, name in enumerate(store.names) if not is_predicted(out, name)]
    pending = set(todo)
    done = [t for t in range(len(store)) if t not in pending]
    size = len(todo) if chunk is None else chunk
    parts = [todo[i : i + max(size, 1)] for i in range(0, len(todo), max(size, 1))]
    kw = {"device": device, "batch": batch, "workers": workers, "save_prob": save_prob, "refine_poses": refine_poses}
    tasks = [
        Task(
            f"segment {store.root.name} {p[0]}:{p[-1] + 1}",
            predict_scans,
            (store.root, out, model_path, p),
            kw,
            gpu=True,
        )
        for p in parts
    ]
    return out, done, tasks


def predict_scans(
    store: SequenceStore | str | Path,
    out: Path,
    model_path: Path,
    scans: list[int],
    *,
    device: str = "auto",
    batch: int = 4,
    workers: int = 0,
    save_prob: bool = False,
    progress: Progress | None = None,
    refine_poses: bool = True,
) -> tuple[int, int, int]:
    """The task: predict ``scans`` of ``store`` into ``out`` (prepared already); (moving points, points, 0)."""
    from sgmos_tools.models.checkpoint import load_checkpoint
    from sgmos_tools.training.distributed import resolve_device
    from sgmos_tools.training.inference import predict_store

    progress = progress or NullProgress()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    dev = resolve_device(device)
    model, _ = load_checkpoint(model_path, device=dev)
    moving = total = 0
    discard_partial_predictions(out, (store.names[t] for t in scans))  # left by a killed try of this task
    with progress.task("segment (network)", total=len(scans)) as bar:
        for p in predict_store(
            model, store, scans, device=dev, batch=batch, workers=workers, refine_poses=refine_poses
        ):
            write_prediction(out, store.names[p.t], p.mos, p.moving_prob if save_prob else None)
            moving += int(np.count_nonzero(p.mos == MOS_MOVING))
            total += p.mos.size
            bar.advance()
    return moving, total, 0


def segment_store(
    store: SequenceStore | str | Path,
    out_dir: str | Path | None = None,
    *,
    model_path: str | Path,
    device: str = "auto",
    batch: int = 4,
    workers: int = 0,
    force: bool = False,
    progress: Progress | None = None,
    save_prob: bool = False,
    executor: Executor | None = None,
    chunk: int | None = None,
    refine_poses: bool = True,
) -> SegmentResult:
    """Run the SG-MOS checkpoint over every scan not yet predicted and write one .label per scan into ``out_dir``
    (default: the store's predictions/); with ``save_prob`` also NNNNNN.prob.npy (moving probability, float16).
    The scans go to ``executor`` (default: this process) in GPU tasks of ``chunk`` scans."""
    progress = progress or NullProgress()
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    if not isinstance(store, SequenceStore):
        store = open_store(store)
    with store_lock(writes_into(store.root, out_dir), "segment"):  # one writer at a time (readers are never blocked)
        out, done, tasks = network_tasks(store, out_dir, model_path=model_path, device=device, batch=batch,
                                         workers=workers, force=force, save_prob=save_prob,
                                         chunk=default_chunk(executor, chunk), refine_poses=refine_poses)  # fmt: skip
        moving, total = predicted_counts(out, store, done)
        counts = executor.map(tasks, "segment (network)", progress)
        compact_records(out)
    moving += sum(c[0] for c in counts)
    total += sum(c[1] for c in counts)
    return SegmentResult(len(store), moving, total, len(done), time.perf_counter() - t0, out, take_repairs(out))


def segment(
    store: SequenceStore | str | Path,
    out_dir: str | Path | None = None,
    *,
    method: str | None = None,
    model_path: str | Path | None = None,
    device: str = "auto",
    batch: int = 4,
    workers: int = 0,
    force: bool = False,
    save_prob: bool = False,
    progress: Progress | None = None,
    executor: Executor | None = None,
    chunk: int | None = None,
    threads: int = 0,
    refine_poses: bool = True,
) -> SegmentResult:
    """Every method behind one call: network when a checkpoint is given (or asked for), else geometric (or
    dufomap when asked for). ``threads`` is DUFOMap's (0: every core; the network's torch threads are set by the
    caller, the geometric method runs a lane per core)."""
    method = method or (METHOD_NETWORK if model_path is not None else METHOD_GEOMETRIC)
    if method == METHOD_NETWORK:
        if model_path is None:
            raise ConfigError("--method network needs --model ckpt.pt (train one with `sgmos-tools train`)")
        return segment_store(
            store,
            out_dir,
            model_path=model_path,
            device=device,
            batch=batch,
            workers=workers,
            force=force,
            progress=progress,
            save_prob=save_prob,
            executor=executor,
            chunk=chunk,
            refine_poses=refine_poses,
        )
    if method not in (METHOD_GEOMETRIC, METHOD_DUFOMAP):
        raise ConfigError(f"--method must be network, geometric or dufomap, got {method!r}")
    if model_path is not None:
        raise ConfigError("--model is used by --method network only")
    if method == METHOD_DUFOMAP:
        from .segment_dufomap import segment_dufomap  # the optional peer: imported only when used

        return segment_dufomap(store, out_dir, force=force, progress=progress, executor=executor, threads=threads)
    from .segment_geometric import segment_geometric  # numba-heavy: imported only when used

    return segment_geometric(store, out_dir, force=force, progress=progress, executor=executor, chunk=chunk)
