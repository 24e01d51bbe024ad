"""preprocess: a scan source -> a sequence store (range images, index maps, points, labels, poses, times)."""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.errors import ConfigError, InputError
from sgmos_tools.frames import parse_slice
from sgmos_tools.io.kitti import read_poses
from sgmos_tools.io.source import Scan, ScanSource
from sgmos_tools.projection import project
from sgmos_tools.sensors import Sensor
from sgmos_tools.store import ScanRecord, SequenceStore, StoreWriter

from .executor import Executor, SerialExecutor, Task
from .progress import NullProgress, Progress


@dataclass
class PreprocessResult:
    store: SequenceStore
    scans: int
    points: int
    skipped: int
    seconds: float
    poses_source: str
    drift: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


class _Stats:
    """Running per-channel sums over valid pixels, for the sequence's own normalisation statistics."""

    def __init__(self) -> None:
        self.n = 0
        self.s = np.zeros(5)
        self.ss = np.zeros(5)

    def add(self, image: np.ndarray) -> None:
        valid = image[0] > 0
        vals = image[:, valid].astype(np.float64)
        self.n += vals.shape[1]
        self.s += vals.sum(axis=1)
        self.ss += (vals * vals).sum(axis=1)

    def result(self) -> dict[str, list[float]] | None:
        if self.n == 0:
            return None
        mean = self.s / self.n
        std = np.sqrt(np.maximum(self.ss / self.n - mean * mean, 1e-12))
        return {"means": mean.round(4).tolist(), "stds": std.round(4).tolist(), "pixels": int(self.n)}


def _load_pose_file(path: Path, n: int) -> np.ndarray:
    p = read_poses(path)
    if p.shape[0] < n:
        raise InputError(path, f"has {p.shape[0]} poses for {n} scans")
    return p[:n]


def preprocess_source(
    source: ScanSource,
    out: str | Path,
    sensor: Sensor,
    *,
    poses: str = "auto",
    force: bool = False,
    workers: int = 0,
    kitti_correction: bool | None = None,
    report_drift: bool = False,
    drift_uncorrected: bool = False,
    progress: Progress | None = None,
) -> PreprocessResult:
    """Project every scan of ``source`` into a store at ``out``; poses by ``poses``.

    ``poses``: 'auto' (the dataset's when present, else KISS-ICP), 'kiss-icp', 'dataset', or a KITTI pose file
    (LiDAR frame). A second run with the same parameters resumes, skipping completed scans. With dataset poses and
    ``report_drift``, one KISS-ICP run reports its drift against them (also the run that gives the poses when
    ``poses`` is 'kiss-icp'); ``drift_uncorrected`` adds a second run without the KITTI vertical-angle correction.
    Without ``report_drift``, dataset or file poses run no odometry at all.
    """
    progress = progress or NullProgress()
    t0 = time.perf_counter()
    dataset_poses = source.dataset_poses()  # read once: for a log this walks the pose topic
    poses_source = ("dataset" if dataset_poses is not None else "kiss-icp") if poses == "auto" else poses
    if poses_source == "dataset" and dataset_poses is None:
        raise InputError(source.path, "has no poses (poses.txt + calib.txt); use --poses kiss-icp or a pose file")
    if poses_source not in {"dataset", "kiss-icp"} and not Path(poses_source).is_file():
        raise InputError(poses_source, "pose file not found (or give kiss-icp / dataset)")
    file_poses = None
    if poses_source not in {"dataset", "kiss-icp"}:
        file_poses = _load_pose_file(Path(poses_source), len(source))
    if kitti_correction is None:
        kitti_correction = source.kind == "kitti"
    if workers < 0:
        raise ConfigError("--workers must be 0 (all cores) or more")

    points_ref = source.points_ref
    params = {"source": source.describe(), "poses": poses_source}
    writer = StoreWriter(out, sensor=sensor, params=params, force=force, points_ref=points_ref)

    run_icp = poses_source == "kiss-icp" or (report_drift and dataset_poses is not None)
    odom = odom_plain = None
    if run_icp:
        from sgmos_tools.odometry import KissOdometry

        odom = KissOdometry(sensor, kitti_correction=kitti_correction)
        both = report_drift and drift_uncorrected and kitti_correction and dataset_poses is not None
        odom_plain = KissOdometry(sensor, kitti_correction=False) if both else None
    records: list[ScanRecord] = []
    times: list[float] = []
    stats = _Stats()
    skipped = 0
    has_point_times = False
    warnings: list[str] = []

    def project_and_write(scan: Scan) -> tuple[Scan, np.ndarray, bool]:
        """Project and store one scan (runs on a worker thread; the numba kernel releases the GIL)."""
        n = scan.points.shape[0]
        if scan.labels is not None and scan.labels.shape[0] != n:
            raise InputError(source.path, f"scan {scan.name}: {scan.labels.shape[0]} labels for {n} points")
        if writer.is_done(scan.name):
            return scan, writer.range_image(scan.name), True
        proj = project(scan.points, sensor)
        writer.write_scan(
            scan.name,
            points=scan.points,
            image=proj.image,
            index=proj.index,
            row=proj.row,
            col=proj.col,
            labels=scan.labels,
            point_times=scan.point_times,
        )
        return scan, proj.image, False

    threads = workers or os.cpu_count() or 1
    with ThreadPoolExecutor(max_workers=threads) as pool, progress.task("preprocess", total=len(source)) as bar:
        # scans are read on this thread and projected ahead on the pool, a bounded number at a time; odometry and
        # the records consume them in order
        for scan, image, done in _ordered(pool, project_and_write, iter(source), depth=2 * threads):
            skipped += done
            has_point_times |= scan.point_times is not None
            stats.add(image)
            if odom is not None:
                odom.register(scan.points, scan.point_times)
                if odom_plain is not None:
                    odom_plain.register(scan.points, scan.point_times)
            records.append(ScanRecord(scan.name, scan.points.shape[0]))
            times.append(scan.stamp)
            bar.advance()

    if not records:
        raise InputError(source.path, "holds no scans")
    warnings.extend(getattr(source, "warnings", []))  # log sources: damage, duplicates, missing fields
    check_sensor = getattr(source, "check_sensor", None)
    if check_sensor is not None:
        warnings.extend(check_sensor(sensor))
    if poses_source == "dataset":
        final_poses = dataset_poses
    elif poses_source == "kiss-icp":
        final_poses = np.asarray(odom.poses)
    else:
        final_poses = file_poses
    drift_report: dict[str, Any] = {}
    if report_drift and dataset_poses is not None and odom is not None:
        from sgmos_tools.odometry import drift

        drift_report["kiss_icp"] = drift(np.asarray(odom.poses), dataset_poses).as_dict()
        drift_report["kiss_icp"]["kitti_correction"] = bool(kitti_correction)
        if odom_plain is not None:
            drift_report["kiss_icp_uncorrected"] = drift(np.asarray(odom_plain.poses), dataset_poses).as_dict()
    store = writer.finalize(
        records,
        poses=final_poses,
        times=np.asarray(times),
        poses_source=poses_source,
        has_labels=source.has_labels,
        has_point_times=has_point_times,
        stats=stats.result(),
        extra={"drift": drift_report} if drift_report else None,
    )
    return PreprocessResult(
        store,
        len(records),
        sum(r.points for r in records),
        skipped,
        time.perf_counter() - t0,
        poses_source,
        drift_report,
        warnings,
    )


def _ordered(pool: ThreadPoolExecutor, fn: Any, items: Iterator[Any], depth: int) -> Iterator[Any]:
    """``map(fn, items)`` on ``pool`` with at most ``depth`` items in flight, results in input order.

    Work already submitted when ``items`` fails is left to finish (the pool waits for it), so an interrupted run
    keeps every scan it had read.
    """
    queue: deque[Future[Any]] = deque()
    for item in items:
        queue.append(pool.submit(fn, item))
        if len(queue) >= depth:
            yield queue.popleft().result()
    while queue:
        yield queue.popleft().result()


def preprocess_input(
    input: str | Path,
    out: str | Path,
    *,
    sensor: str | Sensor = "hdl64",
    poses: str = "auto",
    sequences: list[str] | None = None,
    topic: str | None = None,
    poses_topic: str | None = None,
    time_source: str = "header",
    frames: str | None = None,
    workers: int = 0,
    force: bool = False,
    report_drift: bool = False,
    drift_uncorrected: bool = False,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> list[PreprocessResult]:
    """Preprocess every sequence an input path holds; several sequences go to ``out/<sequence>``.

    One task per sequence or log (odometry is sequential within one), run by ``executor`` (default: here).
    """
    from sgmos_tools.io.detect import open_sources
    from sgmos_tools.sensors import get_sensor

    sensor_obj = get_sensor(sensor)
    open_kw = {"topic": topic, "frames": frames, "time_source": time_source, "poses_topic": poses_topic}
    sources = open_sources(Path(input), sequences=sequences, **{**open_kw, "frames": parse_slice(frames)})
    if poses_topic is not None and poses == "auto":
        poses = "dataset"  # the log source serves the topic's poses as its dataset poses
    opts = {"poses": poses, "force": force, "workers": workers, "report_drift": report_drift,
            "drift_uncorrected": drift_uncorrected}  # fmt: skip
    tasks = []
    for src in sources:
        name = getattr(src, "sequence", src.path.stem)
        target = Path(out) if len(sources) == 1 else Path(out) / name
        seq = name if sequences else None  # the task reopens just this sequence of a dataset root
        tasks.append(Task(f"preprocess {name}", preprocess_one, (Path(input), seq, target, sensor_obj, open_kw, opts)))
    return (executor or SerialExecutor()).map(tasks, "preprocess", progress)


def preprocess_one(
    input: Path,
    sequence: str | None,
    target: Path,
    sensor: Sensor,
    open_kw: dict[str, Any],
    opts: dict[str, Any],
    progress: Progress | None = None,
) -> PreprocessResult:
    """The task: open one sequence (of a dataset root) or the log at ``input`` and preprocess it to ``target``."""
    from sgmos_tools.io.detect import open_sources

    kw = {**open_kw, "frames": parse_slice(open_kw.get("frames"))}
    (src,) = open_sources(input, sequences=[sequence] if sequence is not None else None, **kw)
    return preprocess_source(src, target, sensor, progress=progress, **opts)
