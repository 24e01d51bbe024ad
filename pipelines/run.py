"""run: raw LiDAR data -> store (projection + poses) -> moving labels -> static map, in one resumable job.

Layout under ``out``: ``store/`` (one sub-folder per sequence when the input holds several), predictions in each
store's ``predictions/``, and ``map.ply`` (``<sequence>-map.ply`` when several). A rerun with the same arguments
resumes every stage. The segmentation is the network when a checkpoint is given, else the geometric method (or
the DUFOMap peer when asked for).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from sgmos_tools.errors import CheckpointError, ConfigError
from sgmos_tools.io.kinds import guess_kind
from sgmos_tools.store import SequenceStore, open_store
from sgmos_tools.store.lock import store_lock
from sgmos_tools.store.predictions import compact_records

from .executor import Executor, SerialExecutor, Task, default_chunk
from .progress import NullProgress, Progress

R = TypeVar("R")


@dataclass
class SequenceRun:
    """What one sequence went through: its store, predictions and map, and seconds per stage."""

    name: str
    store: Path
    scans: int
    points: int
    moving_points: int
    predictions: Path
    map_path: Path | None
    map_points: int | None
    method: str
    resumed_scans: int = 0  # scans whose predictions an earlier run had written
    stage_seconds: dict[str, float] = field(default_factory=dict)
    extra_files: list[Path] = field(default_factory=list)  # e.g. the map's metadata

    @property
    def moving_fraction(self) -> float:
        return self.moving_points / self.points if self.points else 0.0


@dataclass
class RunResult:
    out: Path
    sequences: list[SequenceRun]
    seconds: float
    stage_seconds: dict[str, float]
    warnings: list[str] = field(default_factory=list)

    @property
    def files(self) -> list[Path]:
        """Everything the run wrote that a user opens next: stores, prediction folders, maps."""
        out: list[Path] = []
        for s in self.sequences:
            out += [s.store, s.predictions]
            if s.map_path is not None:
                out.append(s.map_path)
            out += s.extra_files
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "out": str(self.out),
            "seconds": round(self.seconds, 3),
            "stage_seconds": {k: round(v, 3) for k, v in self.stage_seconds.items()},
            "sequences": [
                {
                    "name": s.name,
                    "store": str(s.store),
                    "scans": s.scans,
                    "points": s.points,
                    "moving_points": s.moving_points,
                    "moving_fraction": s.moving_fraction,
                    "method": s.method,
                    "resumed_scans": s.resumed_scans,
                    "predictions": str(s.predictions),
                    "map": None if s.map_path is None else str(s.map_path),
                    "map_points": s.map_points,
                    "stage_seconds": {k: round(v, 3) for k, v in s.stage_seconds.items()},
                }
                for s in self.sequences
            ],
            "files": [str(f) for f in self.files],
            "warnings": self.warnings,
        }


def _timed(fn: Callable[[], R]) -> tuple[R, float]:
    t0 = time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t0


def _uniform_for_geometric(input: Path, sensor: Any) -> Any:
    """The geometric method reads uniform range images: a beam-mode sensor (given or declared) is used uniform, at
    the `GEOMETRIC_COLUMNS` its settings were tuned at when the table has more."""
    from sgmos_tools.detect import GEOMETRIC_COLUMNS
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.sensors.declared import data_sensor

    chosen = get_sensor(sensor) if sensor is not None else (data_sensor(input) or (None,))[0]
    if chosen is None or chosen.projection == "uniform":
        return sensor
    return chosen.with_projection("uniform").with_resolution(W=min(chosen.W, GEOMETRIC_COLUMNS))


def _checkpoint_sensor(model: Path) -> Any:
    """The sensor a checkpoint was trained for (read with weights_only, as every checkpoint load)."""
    from sgmos_tools.models.checkpoint import read_checkpoint
    from sgmos_tools.sensors import Sensor
    from sgmos_tools.training.demo import resolve_model

    model = resolve_model(model)
    ckpt = read_checkpoint(model)
    try:
        return Sensor.from_dict(dict(ckpt["sensor"]))
    except (ConfigError, TypeError, ValueError) as e:
        raise CheckpointError(model, f"bad sensor in checkpoint: {e}") from None


def _stores(
    input: Path, out: Path, preprocess_kw: dict[str, Any], force: bool, progress: Progress, executor: Executor
) -> tuple[list[SequenceStore], float, list[str]]:
    """Stage 1 (projection and poses): the input's stores; an input that already is a store is used as it is."""
    if guess_kind(input) == "store":
        store = open_store(input)
        if preprocess_kw.get("residuals"):  # a store input still gets the cache it was asked for
            from sgmos_tools.store.residuals import write_residuals

            with progress.task("residual images", total=len(store)) as bar:
                store = write_residuals(store, preprocess_kw["residuals"], on_scan=bar.advance)
        return [store], 0.0, []
    from .preprocess import preprocess_input

    results, sec = _timed(
        lambda: preprocess_input(
            input, out / "store", force=force, progress=progress, executor=executor, **preprocess_kw
        )
    )
    warnings = [w for r in results for w in r.warnings]
    return [open_store(r.store.root) for r in results], sec, warnings


def _segment_tasks(
    store: SequenceStore,
    *,
    model: Path | None,
    device: str,
    batch: int,
    force: bool,
    geometric: dict[str, Any],
    chunk: int | None,
    method: str = "geometric",
    refine_poses: bool = True,
) -> tuple[Path, int, list[Task]]:
    """(predictions folder, points of the scans an earlier run labelled, tasks) of one store."""
    if method == "dufomap":
        from .segment_dufomap import dufomap_tasks

        out, tasks = dufomap_tasks(store, None, force=force)
        return out, 0, tasks
    if model is None:
        from .segment_geometric import geometric_tasks

        out, tasks = geometric_tasks(store, None, force=force, chunk=chunk, **geometric)
        return out, 0, tasks
    from .segment import network_tasks

    out, done, tasks = network_tasks(store, store.predictions_dir, model_path=model, device=device, batch=batch,
                                     force=force, save_prob=True, chunk=chunk, refine_poses=refine_poses)  # fmt: skip
    return out, len(done), tasks


def _done_counts(store: SequenceStore, out: Path, tasks: list[Task]) -> tuple[int, int]:
    """(moving, points) of the scans no task covers (labelled by an earlier network run)."""
    from sgmos_tools.labels import PRED_MOVING
    from sgmos_tools.store.predictions import read_prediction

    covered = {t for task in tasks for t in task.args[3]}
    moving = total = 0
    for t in range(len(store)):
        if t not in covered:
            n = store.num_points(t)
            moving += int((read_prediction(out, store.names[t], expected=n) == PRED_MOVING).sum())
            total += n
    return moving, total


def _too_short(stores: list[Any], geometric: dict[str, Any]) -> list[str]:
    """A warning per store too short for the geometric method to label anything moving: a point is moving only
    when ``min_free`` other scans saw through it (real KITTI frame 0 with two scans: 0 of 88 movers)."""
    from sgmos_tools.detect import GeometricParams

    need = GeometricParams.from_kwargs(**geometric).min_free
    return [
        f"{s.root}: {len(s)} scan(s); the geometric method labels a point moving only when {need} other scans saw "
        f"through it, so this sequence gets no moving labels (give it {need + 1} scans or more)"
        for s in stores
        if len(s) <= need
    ]


def _method(method: str | None, model: str | Path | None, geometric: dict[str, Any] | None) -> str:
    """The segmentation method asked for, checked against the options that only one method reads."""
    method = method or ("network" if model is not None else "geometric")
    if method not in ("network", "geometric", "dufomap"):
        raise ConfigError(f"--method must be network, geometric or dufomap, got {method!r}")
    if (method == "network") != (model is not None):
        raise ConfigError("--method network needs --model, and --model is read by --method network only")
    if geometric and method != "geometric":
        raise ConfigError("--geo sets the geometric method's parameters; it is not read by --method " + method)
    if method == "dufomap":
        from sgmos_tools.peers.dufomap import load_dufomap

        load_dufomap()  # a missing extra is told now, not after preprocessing
    return method


def run_all(
    input: str | Path,
    out: str | Path,
    *,
    model: str | Path | None = None,
    sensor: str | None = None,
    poses: str = "auto",
    sequences: list[str] | None = None,
    topic: str | None = None,
    poses_topic: str | None = None,
    frames: str | None = None,
    workers: int = 0,
    residuals: int = 0,
    voxel: float = 0.1,
    dilate: float = 0.3,
    dilate_world: float = 0.05,
    map: bool = True,
    device: str = "auto",
    batch: int = 4,
    force: bool = False,
    progress: Progress | None = None,
    geometric: dict[str, Any] | None = None,
    executor: Executor | None = None,
    chunk: int | None = None,
    method: str | None = None,
    refine_poses: bool = True,
) -> RunResult:
    """preprocess (projection + poses) -> segment -> build-map for every sequence of ``input`` into ``out``.

    Each stage is a list of tasks (preprocess and build-map one per sequence, segment one per ``chunk`` scans)
    that ``executor`` runs (default: here, in order); stages follow each other, so every task reads finished
    stores from the filesystem. ``method``: network, geometric or dufomap (default: network with a checkpoint,
    else geometric). ``refine_poses``: the network compares the scans through poses refined per pair (as the
    geometric method always does when its ``refine_poses`` parameter is on).
    """
    from .build_map import build_map

    progress = progress or NullProgress()
    executor = executor or SerialExecutor()
    if voxel < 0:
        raise ConfigError("--voxel must be >= 0")
    method = _method(method, model, geometric)
    t0 = time.perf_counter()
    input, out = Path(input), Path(out)
    if sensor is None and model is not None:
        sensor = _checkpoint_sensor(Path(model))  # preprocess at the network's size, not hdl64's
    if model is None and guess_kind(input) != "store":
        sensor = _uniform_for_geometric(input, sensor)
    pre_kw: dict[str, Any] = dict(sensor=sensor, poses=poses, sequences=sequences, topic=topic, poses_topic=poses_topic)
    pre_kw |= dict(frames=frames, workers=workers, residuals=residuals)
    stores, pre_sec, warnings = _stores(input, out, pre_kw, force, progress, executor)
    if method == "geometric":
        warnings += _too_short(stores, geometric or {})
    chunk = default_chunk(executor, chunk)

    # stage 2: labels, every store's tasks in one list so that the executor spreads them all
    seg_t0 = time.perf_counter()
    with contextlib.ExitStack() as held:  # one writer at a time: every store's lock while its labels are written
        for s in stores:
            held.enter_context(store_lock(s.root, "run (segment)"))
        plans = [
            _segment_tasks(s, model=None if model is None else Path(model), device=device, batch=batch,
                           force=force, geometric=geometric or {}, chunk=chunk, method=method,
                           refine_poses=refine_poses)
            for s in stores
        ]  # fmt: skip
        all_tasks = [t for _, _, tasks in plans for t in tasks]
        counts = executor.map(all_tasks, "segment", progress)
        seconds = executor.last_seconds
        for pred, _, _ in plans:
            compact_records(pred)  # the digest journal one sorted line a file, whatever order tasks wrote in
    seg_sec = time.perf_counter() - seg_t0

    # stage 3: one map per store
    map_paths = [out / ("map.ply" if len(stores) == 1 else f"{s.root.name}-map.ply") for s in stores]
    maps: list[Any] = [None] * len(stores)
    map_seconds = [0.0] * len(stores)
    map_sec = 0.0
    if map:
        map_t0 = time.perf_counter()
        map_tasks = [
            Task(f"build-map {s.root.name}", build_map, (s.root, p),
                 {"labels": "predictions", "voxel": voxel, "drop_moving": True, "dilate": dilate,
                  "dilate_world": dilate_world})
            for s, p in zip(stores, map_paths, strict=True)
        ]  # fmt: skip
        maps = executor.map(map_tasks, "build-map", progress)
        map_seconds = executor.last_seconds
        map_sec = time.perf_counter() - map_t0

    runs: list[SequenceRun] = []
    k = 0
    for i, (store, (pred, n_done, tasks)) in enumerate(zip(stores, plans, strict=True)):
        mine = counts[k : k + len(tasks)]
        mine_sec = sum(seconds[k : k + len(tasks)])
        k += len(tasks)
        moving, total = (0, 0) if model is None else _done_counts(store, pred, tasks)
        moving += sum(c[0] for c in mine)
        total += sum(c[1] for c in mine)
        resumed = n_done + sum(c[2] for c in mine)
        res = maps[i]
        if res is not None:
            warnings += list(getattr(res, "warnings", []))
        runs.append(
            SequenceRun(
                name=input.stem if len(stores) == 1 and store.root != input else store.root.name,
                store=store.root,
                scans=len(store),
                points=int(total),
                moving_points=int(moving),
                predictions=pred,
                map_path=None if res is None else Path(res.out),
                map_points=None if res is None else int(res.map_points),
                method=method,
                resumed_scans=int(resumed),
                # each task's own seconds (their sum exceeds the stage's wall time when tasks ran in parallel)
                stage_seconds={"preprocess": pre_sec / len(stores), "segment": mine_sec, "build-map": map_seconds[i]},
                extra_files=[Path(res.meta)] if res is not None and getattr(res, "meta", None) else [],
            )
        )
    totals = {"preprocess": pre_sec, "segment": seg_sec, "build-map": map_sec}
    return RunResult(out, runs, time.perf_counter() - t0, totals, warnings)
