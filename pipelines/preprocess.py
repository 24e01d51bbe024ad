"""preprocess: a scan source -> a sequence store (range images, index maps, points, labels, poses, times).

The orchestration lives here: pose choice, the store's parameters, resume (:func:`resume_skip`), the thread pool,
odometry, the warnings and the manifest. One scan's checks, deskew, projection and files are the library's
(sgmos_tools/ingest/scan.py), and so are the deskew twists (sgmos_tools/ingest/deskew_plan.py).
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from sgmos_tools.errors import ConfigError, InputError
from sgmos_tools.frame_ranges import parse_slice
from sgmos_tools.ingest.deskew_plan import Planned, deskew_plan, kiss_deskew_plan
from sgmos_tools.ingest.scan import CheckedScan, checked_scan, scan_check_params, write_scan
from sgmos_tools.ingest.scan_checks import ScanCheckLog
from sgmos_tools.io.kitti import read_poses
from sgmos_tools.io.source import ScanSource
from sgmos_tools.sensors import Sensor
from sgmos_tools.store import ScanRecord, SequenceStore, StoreWriter
from sgmos_tools.store.residuals import MAX_RESIDUALS

from .executor import Executor, SerialExecutor, Task
from .progress import NullProgress, Progress

if TYPE_CHECKING:
    from sgmos_tools.ingest.odometry import KissOdometry


@dataclass
class PreprocessResult:
    """What preprocessing one sequence gave: its store, scans and points stored, scans a resume skipped, the time
    taken, where the poses came from, the drift report (with --report-drift) and the warnings to show."""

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
    """The first ``n`` poses of a KITTI pose file; InputError when it holds fewer than the source's scans."""
    p = read_poses(path)
    if p.shape[0] < n:
        raise InputError(path, f"has {p.shape[0]} poses for {n} scans")
    return p[:n]


def describe_poses(source: ScanSource, poses_source: str) -> str:
    """What the store reports as its poses' origin: a log's pose topic by its kind ('tf (/tf)'), else as given."""
    topic = getattr(source, "poses_topic", None)
    if poses_source != "dataset" or topic is None:
        return poses_source
    from sgmos_tools.io.ros.messages import ODOMETRY, POSE_STAMPED, TF_MESSAGE, normalize_type

    typename = normalize_type(getattr(source, "table", {}).get(topic, ("?",))[0])
    kind = {TF_MESSAGE: "tf", ODOMETRY: "odometry", POSE_STAMPED: "pose"}.get(typename, "topic")
    return f"{kind} ({topic})"


@dataclass(frozen=True)
class _Poses:
    """Where the store's poses come from ('dataset', 'kiss-icp' or a pose file's path), and the poses known before
    any scan is read: the dataset's (read once: for a log this walks the pose topic) and a pose file's."""

    source: str
    dataset: np.ndarray | None
    file: np.ndarray | None

    @property
    def known(self) -> np.ndarray | None:
        """The poses the store takes that exist before projection (None: KISS-ICP gives them as it runs)."""
        return self.dataset if self.source == "dataset" else self.file


def _choose_poses(source: ScanSource, poses: str) -> _Poses:
    """Resolve ``poses`` ('auto', 'dataset', 'kiss-icp' or a pose file) against what ``source`` offers; InputError
    when the dataset has none or the file is missing or short."""
    dataset_poses = source.dataset_poses()
    poses_source = ("dataset" if dataset_poses is not None else "kiss-icp") if poses == "auto" else poses
    if poses_source == "dataset" and dataset_poses is None:
        raise InputError(source.path, "has no poses (poses.txt + calib.txt); use --poses kiss-icp or a pose file")
    if poses_source not in {"dataset", "kiss-icp"} and not Path(poses_source).is_file():
        raise InputError(poses_source, "pose file not found (or give kiss-icp / dataset)")
    file_poses = None
    if poses_source not in {"dataset", "kiss-icp"}:
        file_poses = _load_pose_file(Path(poses_source), len(source))
    return _Poses(poses_source, dataset_poses, file_poses)


def _check_options(workers: int, deskew: str) -> None:
    """ConfigError for a --workers or --deskew value preprocess cannot run with."""
    if workers < 0:
        raise ConfigError("--workers must be 0 (all cores) or more")
    if deskew not in {"auto", "off"}:
        raise ConfigError("--deskew must be auto or off")


def _store_params(source: ScanSource, poses_source: str, deskew: str) -> dict[str, Any]:
    """The parameters a store is keyed on: a resume with other ones would mix two kinds of scans, so it is refused.

    The scan checks count: a store written before (or with other) checks holds other points."""
    params: dict[str, Any] = {"source": source.describe(), "poses": poses_source}
    params["scan_checks"] = scan_check_params()
    if deskew != "auto":
        params["deskew"] = deskew
    return params


def _odometries(
    sensor: Sensor, poses: _Poses, *, kitti_correction: bool, report_drift: bool, drift_uncorrected: bool
) -> tuple[KissOdometry | None, KissOdometry | None]:
    """The KISS-ICP runs this job needs: (one when it gives the poses or reports drift, else None; a second without
    the KITTI correction for ``drift_uncorrected``, else None). Dataset or file poses alone run none."""
    run_icp = poses.source == "kiss-icp" or (report_drift and poses.dataset is not None)
    if not run_icp:
        return None, None
    from sgmos_tools.ingest.odometry import KissOdometry

    odom = KissOdometry(sensor, kitti_correction=kitti_correction)
    both = report_drift and drift_uncorrected and kitti_correction and poses.dataset is not None
    return odom, KissOdometry(sensor, kitti_correction=False) if both else None


def resume_skip(writer: StoreWriter, name: str, points: int) -> bool:
    """The resume decision, made here only: True when an earlier run of this store finished scan ``name`` (of
    ``points`` points) and its files pass the writer's checks (sizes and recorded digests), so it is skipped (its
    range image read back for the statistics); a damaged scan is projected and written again."""
    return writer.is_done(name, points)


class _Stored(NamedTuple):
    """One scan back from a worker: as checked, its range image, and whether it was skipped on resume, deskewed,
    or projected without its ring field (its numbering did not fit the beams)."""

    checked: CheckedScan
    image: np.ndarray
    skipped: bool
    deskewed: bool
    ring_ignored: bool


def _store_one(item: Planned, *, writer: StoreWriter, sensor: Sensor, path: Path) -> _Stored:
    """Check one planned scan (unless the plan did), then skip it on resume or deskew, project and store it.

    Runs on a worker thread; everything the sequence gathers is returned, not shared."""
    checked = item.checked or checked_scan(item.scan, sensor, path)
    name = checked.scan.name
    if resume_skip(writer, name, checked.scan.points.shape[0]):
        # a skipped deskewed scan counts in the manifest as when it was written
        return _Stored(checked, writer.range_image(name), True, writer.deskewed(name), False)
    written = write_scan(checked, writer, sensor, twist=item.twist, to_end=item.to_end)
    return _Stored(checked, written.image, False, written.deskewed, written.ring_ignored)


@dataclass
class _Tally:
    """What the scan loop gathers, in scan order, for the manifest, the summary and the warnings."""

    checks: ScanCheckLog
    records: list[ScanRecord] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    stats: _Stats = field(default_factory=_Stats)
    skipped: int = 0
    has_point_times: bool = False
    deskewed: int = 0
    ring_misfits: list[str] = field(default_factory=list)  # scans whose ring numbering did not fit the beams


def _store_scans(
    source: ScanSource,
    writer: StoreWriter,
    sensor: Sensor,
    *,
    odom: KissOdometry | None,
    odom_plain: KissOdometry | None,
    kiss_deskew: bool,
    deskew_poses: np.ndarray | None,
    workers: int,
    progress: Progress,
) -> _Tally:
    """Read the scans on this thread and store them on a pool, a bounded number ahead; odometry and the tally
    consume them in order (odometry after projection, unless the KISS-ICP deskew plan registered them first)."""
    tally = _Tally(ScanCheckLog(source.path.name))
    threads = workers or os.cpu_count() or 1
    work = partial(_store_one, writer=writer, sensor=sensor, path=source.path)
    with ThreadPoolExecutor(max_workers=threads) as pool, progress.task("preprocess", total=len(source)) as bar:
        if kiss_deskew and odom is not None:
            items = kiss_deskew_plan(iter(source), sensor, odom, source.path)
        else:
            items = deskew_plan(iter(source), deskew_poses)
        for done in _ordered(pool, work, items, depth=2 * threads):
            scan = done.checked.scan
            tally.skipped += done.skipped
            tally.deskewed += done.deskewed
            if done.ring_ignored:
                tally.ring_misfits.append(scan.name)
            tally.checks.add(scan.name, done.checked.check)
            tally.checks.add_times(scan.name, done.checked.time_problem, scan.point_times is not None)
            tally.has_point_times |= scan.point_times is not None
            tally.stats.add(done.image)
            if odom is not None and not kiss_deskew:  # the KISS-ICP plan registered it before projection
                odom.register(scan.points, scan.point_times)
                if odom_plain is not None:
                    odom_plain.register(scan.points, scan.point_times)
            tally.records.append(ScanRecord(scan.name, scan.points.shape[0]))
            tally.times.append(scan.stamp)
            bar.advance()
    return tally


def _warnings(source: ScanSource, tally: _Tally, sensor: Sensor, writer: StoreWriter) -> list[str]:
    """The job's warnings: the source's own (log damage, duplicates, missing fields), one summary each for
    degenerate scans and point times, the damaged scans of a resumed store that were written again, ill-fitting
    ring fields, and the source's doubts about ``sensor``."""
    warnings: list[str] = list(getattr(source, "warnings", []))
    warnings.extend(tally.checks.warnings())
    if (repaired := writer.repair_note()) is not None:
        warnings.append(repaired)
    if tally.ring_misfits:
        warnings.append(
            f"{source.path.name}: the ring field of {len(tally.ring_misfits)} scans (first {min(tally.ring_misfits)}) "
            f"does not fit the beams of sensor {sensor.name!r}; their rows come from the nearest beam"
        )
    check_sensor = getattr(source, "check_sensor", None)
    if check_sensor is not None:
        warnings.extend(check_sensor(sensor))
    return warnings


def _final_poses(poses: _Poses, odom: KissOdometry | None) -> np.ndarray:
    """The poses the store keeps: the dataset's, KISS-ICP's, or the pose file's."""
    if poses.source == "dataset":
        assert poses.dataset is not None  # _choose_poses refused a dataset without poses
        return poses.dataset
    if poses.source == "kiss-icp":
        assert odom is not None  # _odometries runs KISS-ICP whenever it gives the poses
        return np.asarray(odom.poses)
    assert poses.file is not None
    return poses.file


def _drift_report(
    poses: _Poses,
    odom: KissOdometry | None,
    odom_plain: KissOdometry | None,
    *,
    report_drift: bool,
    kitti_correction: bool,
) -> dict[str, Any]:
    """KISS-ICP's drift against the dataset's poses (with --report-drift; also uncorrected when that ran), or {}."""
    report: dict[str, Any] = {}
    if report_drift and poses.dataset is not None and odom is not None:
        from sgmos_tools.ingest.odometry import drift

        report["kiss_icp"] = drift(np.asarray(odom.poses), poses.dataset).as_dict()
        report["kiss_icp"]["kitti_correction"] = bool(kitti_correction)
        if odom_plain is not None:
            report["kiss_icp_uncorrected"] = drift(np.asarray(odom_plain.poses), poses.dataset).as_dict()
    return report


def _deskew_meta(poses_source: str, from_poses: bool, kiss_deskew: bool, scans: int) -> dict[str, Any] | None:
    """How the stored scans were deskewed, for the manifest (None: not at all)."""
    if from_poses:
        return {"method": f"constant twist from {poses_source} poses", "scans": scans}
    if kiss_deskew:
        return {
            "method": "constant twist from KISS-ICP poses (previous to current scan), into the last firing's frame",
            "scans": scans,
        }
    return None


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
    deskew: str = "auto",
    residuals: int = 0,
    progress: Progress | None = None,
) -> PreprocessResult:
    """Project every scan of ``source`` into a store at ``out``; poses by ``poses``; with ``residuals`` N, cache
    N LMNet residual images per scan (sgmos_tools/store/residuals.py; resumable like the scans).

    ``poses``: 'auto' (the dataset's when present, else KISS-ICP), 'kiss-icp', 'dataset', or a KITTI pose file
    (LiDAR frame). A second run with the same parameters resumes, skipping completed scans (:func:`resume_skip`).
    With dataset poses and ``report_drift``, one KISS-ICP run reports its drift against them (also the run that
    gives the poses when ``poses`` is 'kiss-icp'); ``drift_uncorrected`` adds a second run without the KITTI
    vertical-angle correction. Without ``report_drift``, dataset or file poses run no odometry at all.
    ``deskew`` 'auto': scans with per-point times are deskewed into the frame of their stamp with the dataset /
    file poses (see :func:`sgmos_tools.ingest.deskew_plan.deskew_plan`), 'off': never.
    """
    progress = progress or NullProgress()
    t0 = time.perf_counter()
    chosen = _choose_poses(source, poses)
    if kitti_correction is None:
        kitti_correction = source.kind == "kitti"
    _check_options(workers, deskew)
    points_ref = source.points_ref
    # a referenced source (KITTI .bin files) has no per-point times; its points stay referenced, never deskewed
    deskew_poses = chosen.known if deskew == "auto" and points_ref is None else None
    # with KISS-ICP poses the stored scan is deskewed with KISS-ICP's own motion estimate (kiss_deskew_plan)
    kiss_deskew = deskew == "auto" and points_ref is None and chosen.source == "kiss-icp"
    params = _store_params(source, chosen.source, deskew)
    writer = StoreWriter(out, sensor=sensor, params=params, force=force, points_ref=points_ref)
    odom, odom_plain = _odometries(
        sensor,
        chosen,
        kitti_correction=kitti_correction,
        report_drift=report_drift,
        drift_uncorrected=drift_uncorrected,
    )
    tally = _store_scans(
        source,
        writer,
        sensor,
        odom=odom,
        odom_plain=odom_plain,
        kiss_deskew=kiss_deskew,
        deskew_poses=deskew_poses,
        workers=workers,
        progress=progress,
    )
    if not tally.records:
        raise InputError(source.path, "holds no scans")
    warnings = _warnings(source, tally, sensor, writer)
    final_poses = _final_poses(chosen, odom)
    drift_report = _drift_report(chosen, odom, odom_plain, report_drift=report_drift, kitti_correction=kitti_correction)
    extra: dict[str, Any] = {"drift": drift_report} if drift_report else {}
    deskew_meta = _deskew_meta(chosen.source, deskew_poses is not None, kiss_deskew, tally.deskewed)
    if deskew_meta is not None:
        extra["deskew"] = deskew_meta
    store = writer.finalize(
        tally.records,
        poses=final_poses,
        times=np.asarray(tally.times),
        poses_source=describe_poses(source, chosen.source),
        has_labels=source.has_labels,
        has_point_times=tally.has_point_times,
        stats=tally.stats.result(),
        extra=extra or None,
    )
    if residuals:
        from sgmos_tools.store.residuals import write_residuals

        with progress.task(f"residual images ({residuals} per scan)", total=len(store)) as bar:
            store = write_residuals(store, residuals, on_scan=bar.advance)
    return PreprocessResult(
        store,
        len(tally.records),
        sum(r.points for r in tally.records),
        tally.skipped,
        time.perf_counter() - t0,
        describe_poses(source, chosen.source),
        drift_report,
        warnings,
    )


def _ordered(pool: ThreadPoolExecutor, fn: Callable[[Any], Any], items: Iterator[Any], depth: int) -> Iterator[Any]:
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
    sensor: str | Sensor | None = None,
    poses: str = "auto",
    sequences: list[str] | None = None,
    topic: str | None = None,
    poses_topic: str | None = None,
    time_source: str = "header",
    frames: str | None = None,
    workers: int = 0,
    force: bool = False,
    deskew: str = "auto",
    report_drift: bool = False,
    drift_uncorrected: bool = False,
    residuals: int = 0,
    progress: Progress | None = None,
    executor: Executor | None = None,
) -> list[PreprocessResult]:
    """Preprocess every sequence an input path holds; several sequences go to ``out/<sequence>``.

    ``sensor`` None: the sensor the data declares (sim.json, an Ouster metadata JSON beside it), else hdl64; a
    given sensor whose image differs from the declared one is refused unless ``force``. One task per sequence or
    log (odometry is sequential within one), run by ``executor`` (default: here).
    """
    from sgmos_tools.io.open import open_sources
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.sensors.declared import check_declared, data_sensor

    if not 0 <= residuals <= MAX_RESIDUALS:
        raise ConfigError(f"--residuals must be 1..{MAX_RESIDUALS} (or 0: none), got {residuals}")
    declared = data_sensor(input)
    if sensor is None:
        sensor_obj = declared[0] if declared is not None else get_sensor("hdl64")
    else:
        sensor_obj = get_sensor(sensor)
        check_declared(sensor_obj, declared, force)
    open_kw: dict[str, Any] = {"topic": topic, "frames": frames, "time_source": time_source, "poses_topic": poses_topic}
    sources = open_sources(Path(input), sequences=sequences, **{**open_kw, "frames": parse_slice(frames)})
    if poses_topic is not None and poses == "auto":
        poses = "dataset"  # the log source serves the topic's poses as its dataset poses
    opts = {"poses": poses, "force": force, "workers": workers, "report_drift": report_drift,
            "drift_uncorrected": drift_uncorrected, "deskew": deskew, "residuals": residuals}  # fmt: skip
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
    from sgmos_tools.io.open import open_sources

    kw = {**open_kw, "frames": parse_slice(open_kw.get("frames"))}
    (src,) = open_sources(input, sequences=[sequence] if sequence is not None else None, **kw)
    return preprocess_source(src, target, sensor, progress=progress, **opts)
