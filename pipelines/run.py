"""run: raw LiDAR data -> store (projection + poses) -> moving labels -> static map, in one resumable job.

Layout under ``out``: ``store/`` (one sub-folder per sequence when the input holds several), predictions in each
store's ``predictions/``, and ``map.ply`` (``<sequence>-map.ply`` when several). A rerun with the same arguments
resumes every stage. The segmentation is the network when a checkpoint is given, else the geometric method.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from sgmos_tools.errors import CheckpointError, ConfigError
from sgmos_tools.io.detect import guess_kind
from sgmos_tools.store import SequenceStore, open_store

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
    """The geometric method reads uniform range images: a beam-mode sensor (given or declared) is used uniform."""
    from sgmos_tools.io.data_sensor import data_sensor
    from sgmos_tools.sensors import get_sensor

    chosen = get_sensor(sensor) if sensor is not None else (data_sensor(input) or (None,))[0]
    return chosen.with_projection("uniform") if chosen is not None and chosen.projection != "uniform" else sensor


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
    input: Path, out: Path, preprocess_kw: dict[str, Any], force: bool, progress: Progress
) -> tuple[list[SequenceStore], float, list[str]]:
    """Stage 1 (projection and poses): the input's stores; an input that already is a store is used as it is."""
    if guess_kind(input) == "store":
        return [open_store(input)], 0.0, []
    from .preprocess import preprocess_input

    results, sec = _timed(
        lambda: preprocess_input(input, out / "store", force=force, progress=progress, **preprocess_kw)
    )
    warnings = [w for r in results for w in r.warnings]
    return [r.store for r in results], sec, warnings


def _segment(
    store: SequenceStore,
    *,
    model: Path | None,
    device: str,
    batch: int,
    force: bool,
    progress: Progress,
    geometric: dict[str, Any],
) -> Any:
    if model is None:
        from .segment_geometric import segment_geometric

        return segment_geometric(store, None, force=force, progress=progress, **geometric)
    from .segment import segment_store

    return segment_store(
        store,
        store.predictions_dir,
        model_path=Path(model),
        device=device,
        batch=batch,
        force=force,
        progress=progress,
        save_prob=True,
    )


def _build_map(store: SequenceStore, path: Path, *, voxel: float, dilate: float, progress: Progress) -> Any:
    """build-map on the fresh predictions, moving points dropped."""
    from .build_map import build_map

    return build_map(store, path, labels="predictions", voxel=voxel, drop_moving=True, dilate=dilate, progress=progress)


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
    voxel: float = 0.1,
    dilate: float = 0.3,
    map: bool = True,
    device: str = "auto",
    batch: int = 4,
    force: bool = False,
    progress: Progress | None = None,
    geometric: dict[str, Any] | None = None,
) -> RunResult:
    """preprocess (projection + poses) -> segment -> build-map for every sequence of ``input`` into ``out``."""
    progress = progress or NullProgress()
    if voxel < 0:
        raise ConfigError("--voxel must be >= 0")
    t0 = time.perf_counter()
    input, out = Path(input), Path(out)
    if sensor is None and model is not None:
        sensor = _checkpoint_sensor(Path(model))  # preprocess at the network's size, not hdl64's
    if model is None and guess_kind(input) != "store":
        sensor = _uniform_for_geometric(input, sensor)
    pre_kw = dict(sensor=sensor, poses=poses, sequences=sequences, topic=topic, poses_topic=poses_topic)
    pre_kw |= dict(frames=frames, workers=workers)
    stores, pre_sec, warnings = _stores(input, out, pre_kw, force, progress)
    runs: list[SequenceRun] = []
    totals = {"preprocess": pre_sec, "segment": 0.0, "build-map": 0.0}
    method = "geometric" if model is None else "network"
    for store in stores:
        seg, seg_sec = _timed(
            lambda s=store: _segment(
                s, model=None if model is None else Path(model), device=device, batch=batch, force=force,
                progress=progress, geometric=geometric or {},
            )
        )  # fmt: skip
        map_path = map_points = None
        map_sec = 0.0
        extra: list[Path] = []
        if map:
            map_path = out / ("map.ply" if len(stores) == 1 else f"{store.root.name}-map.ply")
            res, map_sec = _timed(
                lambda s=store, p=map_path: _build_map(s, p, voxel=voxel, dilate=dilate, progress=progress)
            )
            map_path, map_points = Path(res.out), int(res.map_points)
            extra = [Path(res.meta)] if getattr(res, "meta", None) else []
            warnings += list(getattr(res, "warnings", []))
        stages = {"preprocess": pre_sec / len(stores), "segment": seg_sec, "build-map": map_sec}
        totals["segment"] += seg_sec
        totals["build-map"] += map_sec
        runs.append(
            SequenceRun(
                name=input.stem if len(stores) == 1 and store.root != input else store.root.name,
                store=store.root,
                scans=len(store),
                points=int(seg.total_points),
                moving_points=int(seg.moving_points),
                predictions=Path(seg.out_dir),
                map_path=map_path,
                map_points=map_points,
                method=method,
                resumed_scans=int(seg.skipped),
                stage_seconds=stages,
                extra_files=extra,
            )
        )
    return RunResult(out, runs, time.perf_counter() - t0, totals, warnings)
