"""preprocess: a scan source -> a sequence store (range images, index maps, points, labels, poses, times)."""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sgmos_tools.errors import ConfigError, InputError
from sgmos_tools.frame_ranges import parse_slice
from sgmos_tools.ingest.point_times import MAX_SWEEP_S, sanitize_point_times
from sgmos_tools.ingest.scan_checks import MAX_COORD_M, MIN_POINTS, RANGE_MARGIN, ScanCheck, ScanCheckLog, check_scan
from sgmos_tools.io.kitti import read_poses
from sgmos_tools.io.source import Scan, ScanSource
from sgmos_tools.projection import project
from sgmos_tools.sensors import Sensor
from sgmos_tools.store import ScanRecord, SequenceStore, StoreWriter
from sgmos_tools.store.residuals import MAX_RESIDUALS

from .executor import Executor, SerialExecutor, Task
from .progress import NullProgress, Progress


class _Planned(NamedTuple):
    """One scan as a deskew plan hands it to projection: the twist to deskew it by (None: leave it), whether into
    its last firing's frame (KISS-ICP poses) rather than its first, and its checks when the plan already ran them."""

    scan: Scan
    twist: np.ndarray | None = None
    to_end: bool = False
    checked: tuple[Scan, ScanCheck, str | None] | None = None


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


def _checked(scan: Scan, sensor: Sensor, path: Path | None = None) -> tuple[Scan, ScanCheck, str | None]:
    """The scan without its degenerate points (scan_checks) and with usable point times or none (point_times).

    The returned scan's ``point_times`` are relative to its stamp as the source gave them (repaired ones from
    the first firing, shifted back when that offset is plausible); the problem found in the times, if any.
    """
    n = scan.points.shape[0]
    if scan.labels is not None and scan.labels.shape[0] != n:
        raise InputError(path, f"scan {scan.name}: {scan.labels.shape[0]} labels for {n} points")
    check = check_scan(scan.points, sensor)
    pts, labels, times = scan.points, scan.labels, scan.point_times
    ring = scan.ring if scan.ring is not None and np.shape(scan.ring) == (pts.shape[0],) else None
    if check.keep is not None:
        pts = pts[check.keep]
        labels = None if labels is None else labels[check.keep]
        if times is not None and np.shape(times)[:1] == check.keep.shape:
            times = np.asarray(times)[check.keep]
        ring = None if ring is None else np.asarray(ring)[check.keep]
    clean, problem = sanitize_point_times(times, pts.shape[0])
    if clean is not None and problem is not None:
        first = float(np.min(times))
        clean = clean + (first if abs(first) <= MAX_SWEEP_S else 0.0)
    elif clean is not None:
        clean = np.asarray(times, dtype=np.float64)
    out = Scan(scan.name, pts, scan.stamp, labels=labels, point_times=clean, ring=ring, ring_order=scan.ring_order)
    return out, check, problem


RING_AGREEMENT = 0.5  # share of points whose ring row lies within 2 rows of the nearest beam, below: ring ignored


def _laser_ids(scan: Scan, sensor: Sensor, points: np.ndarray) -> tuple[np.ndarray | None, bool]:
    """(the scan's driver rings as the laser ids the beam-aware projection takes its rows from, or None; whether
    rings were ignored because their numbering does not fit the sensor's beams, e.g. another driver's)."""
    if scan.ring is None or sensor.beams is None or sensor.projection != "beams" or points.shape[0] == 0:
        return None, False
    from sgmos_tools.io.ros.point_layouts import ring_to_laser

    laser = ring_to_laser(scan.ring, scan.ring_order, sensor.beams)
    pick = np.linspace(0, points.shape[0] - 1, min(points.shape[0], 2000)).astype(np.int64)
    near, by_ring = project(points[pick], sensor).row, project(points[pick], sensor, ring=laser[pick]).row
    ok = (near >= 0) & (by_ring >= 0)
    if ok.any() and np.mean(np.abs(near[ok] - by_ring[ok]) <= 2) < RING_AGREEMENT:
        return None, True
    return laser, False


def _load_pose_file(path: Path, n: int) -> np.ndarray:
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
    (LiDAR frame). A second run with the same parameters resumes, skipping completed scans. With dataset poses and
    ``report_drift``, one KISS-ICP run reports its drift against them (also the run that gives the poses when
    ``poses`` is 'kiss-icp'); ``drift_uncorrected`` adds a second run without the KITTI vertical-angle correction.
    Without ``report_drift``, dataset or file poses run no odometry at all.
    ``deskew`` 'auto': scans with per-point times are deskewed into the frame of their stamp with the dataset /
    file poses (see :func:`_deskew_plan`), 'off': never.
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

    if deskew not in {"auto", "off"}:
        raise ConfigError("--deskew must be auto or off")
    known_poses = dataset_poses if poses_source == "dataset" else file_poses
    points_ref = source.points_ref
    # a referenced source (KITTI .bin files) has no per-point times; its points stay referenced, never deskewed
    deskew_poses = known_poses if deskew == "auto" and points_ref is None else None
    # with KISS-ICP poses the stored scan is deskewed with KISS-ICP's own motion estimate (_kiss_deskew_plan)
    kiss_deskew = deskew == "auto" and points_ref is None and poses_source == "kiss-icp"
    params = {"source": source.describe(), "poses": poses_source}
    # a store written before (or with other) scan checks holds other points: resuming it would mix the two
    params["scan_checks"] = {"min_points": MIN_POINTS, "max_coord_m": MAX_COORD_M, "range_margin": RANGE_MARGIN}
    params["scan_checks"]["max_sweep_s"] = MAX_SWEEP_S
    if deskew != "auto":
        params["deskew"] = deskew
    writer = StoreWriter(out, sensor=sensor, params=params, force=force, points_ref=points_ref)

    run_icp = poses_source == "kiss-icp" or (report_drift and dataset_poses is not None)
    odom = odom_plain = None
    if run_icp:
        from sgmos_tools.ingest.odometry import KissOdometry

        odom = KissOdometry(sensor, kitti_correction=kitti_correction)
        both = report_drift and drift_uncorrected and kitti_correction and dataset_poses is not None
        odom_plain = KissOdometry(sensor, kitti_correction=False) if both else None
    records: list[ScanRecord] = []
    times: list[float] = []
    stats = _Stats()
    skipped = 0
    has_point_times = False
    warnings: list[str] = []
    checks = ScanCheckLog(source.path.name)

    deskewed: list[str] = []  # names of the deskewed scans (appended from worker threads)
    ring_misfits: list[str] = []  # scans whose ring numbering did not fit the beams (rows from the nearest beam)

    def project_and_write(item: _Planned) -> tuple[Scan, np.ndarray, bool, ScanCheck, str | None]:
        """Check, deskew, project and store one scan (runs on a worker thread; the numba kernel releases the GIL)."""
        twist, to_end = item.twist, item.to_end
        scan, check, time_problem = item.checked or _checked(item.scan, sensor, source.path)
        if writer.is_done(scan.name, scan.points.shape[0]):  # re-checks its files; False when damaged
            if writer.deskewed(scan.name):  # counted in the manifest as when it was written
                deskewed.append(scan.name)
            return scan, writer.range_image(scan.name), True, check, time_problem
        points, raw = scan.points, None
        # deskew (issue 10) with the checked times only: a scan whose times were dropped stays as it is
        if twist is not None and scan.point_times is not None:
            from sgmos_tools.geometry.deskew import deskew as deskew_points

            ref = float(np.max(scan.point_times)) if to_end else 0.0  # KISS-ICP poses: the frame of the last firing
            points, raw = deskew_points(scan.points, scan.point_times, twist, reference=ref), scan.points
            deskewed.append(scan.name)
        laser, ring_ignored = _laser_ids(scan, sensor, points)
        if ring_ignored:
            ring_misfits.append(scan.name)
        proj = project(points, sensor, ring=laser)
        writer.write_scan(
            scan.name,
            points=points,
            raw_points=raw,
            image=proj.image,
            index=proj.index,
            row=proj.row,
            col=proj.col,
            labels=scan.labels,
            point_times=scan.point_times,
            copy_points=check.changed,
        )
        return scan, proj.image, False, check, time_problem

    threads = workers or os.cpu_count() or 1
    with ThreadPoolExecutor(max_workers=threads) as pool, progress.task("preprocess", total=len(source)) as bar:
        # scans are read on this thread and projected ahead on the pool, a bounded number at a time; odometry and
        # the records consume them in order
        if kiss_deskew and odom is not None:
            items = _kiss_deskew_plan(iter(source), sensor, odom, source.path)
        else:
            items = _deskew_plan(iter(source), deskew_poses)
        for scan, image, done, check, time_problem in _ordered(pool, project_and_write, items, depth=2 * threads):
            skipped += done
            checks.add(scan.name, check)
            checks.add_times(scan.name, time_problem, scan.point_times is not None)
            has_point_times |= scan.point_times is not None
            stats.add(image)
            if odom is not None and not kiss_deskew:  # the KISS-ICP plan registered it before projection
                odom.register(scan.points, scan.point_times)
                if odom_plain is not None:
                    odom_plain.register(scan.points, scan.point_times)
            records.append(ScanRecord(scan.name, scan.points.shape[0]))
            times.append(scan.stamp)
            bar.advance()

    if not records:
        raise InputError(source.path, "holds no scans")
    warnings.extend(getattr(source, "warnings", []))  # log sources: damage, duplicates, missing fields
    warnings.extend(checks.warnings())  # degenerate scans and point times: one summary each
    if (repaired := writer.repair_note()) is not None:  # damaged scans of a resumed store, written again
        warnings.append(repaired)
    if ring_misfits:
        warnings.append(
            f"{source.path.name}: the ring field of {len(ring_misfits)} scans (first {min(ring_misfits)}) does not "
            f"fit the beams of sensor {sensor.name!r}; their rows come from the nearest beam"
        )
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
        from sgmos_tools.ingest.odometry import drift

        drift_report["kiss_icp"] = drift(np.asarray(odom.poses), dataset_poses).as_dict()
        drift_report["kiss_icp"]["kitti_correction"] = bool(kitti_correction)
        if odom_plain is not None:
            drift_report["kiss_icp_uncorrected"] = drift(np.asarray(odom_plain.poses), dataset_poses).as_dict()
    extra: dict[str, Any] = {"drift": drift_report} if drift_report else {}
    if deskew_poses is not None:
        extra["deskew"] = {"method": f"constant twist from {poses_source} poses", "scans": len(deskewed)}
    elif kiss_deskew:
        extra["deskew"] = {
            "method": "constant twist from KISS-ICP poses (previous to current scan), into the last firing's frame",
            "scans": len(deskewed),
        }
    store = writer.finalize(
        records,
        poses=final_poses,
        times=np.asarray(times),
        poses_source=describe_poses(source, poses_source),
        has_labels=source.has_labels,
        has_point_times=has_point_times,
        stats=stats.result(),
        extra=extra or None,
    )
    if residuals:
        from sgmos_tools.store.residuals import write_residuals

        with progress.task(f"residual images ({residuals} per scan)", total=len(store)) as bar:
            store = write_residuals(store, residuals, on_scan=bar.advance)
    return PreprocessResult(
        store,
        len(records),
        sum(r.points for r in records),
        skipped,
        time.perf_counter() - t0,
        describe_poses(source, poses_source),
        drift_report,
        warnings,
    )


def _deskew_plan(scans: Iterator[Scan], poses: np.ndarray | None) -> Iterator[_Planned]:
    """Each scan with the twist to deskew it by (None: leave it), from the poses known before projection.

    Scan k moves as from pose k-1 to pose k over their stamps' interval (constant velocity, as KISS-ICP assumes);
    scan 0 uses poses 0 and 1 over its own time span. Scans without per-point times are left as they are.
    """
    from sgmos_tools.geometry.deskew import twist_between

    prev: Scan | None = None
    for k, scan in enumerate(scans):
        twist = None
        t = scan.point_times
        if poses is not None and t is not None and t.size and len(poses) > 1 and np.isfinite(t).any():
            if k > 0 and prev is not None and scan.stamp > prev.stamp:
                twist = twist_between(poses[k - 1], poses[k], scan.stamp - prev.stamp)
            elif k == 0:
                span = float(np.nanmax(t) - np.nanmin(t))
                twist = twist_between(poses[0], poses[1], span) if span > 1e-4 else None
        prev = scan
        yield _Planned(scan, twist)


def _kiss_deskew_plan(scans: Iterator[Scan], sensor: Sensor, odom: Any, path: Path) -> Iterator[_Planned]:
    """Each scan registered with KISS-ICP first, then with the twist of its estimated motion (None: leave it).

    KISS-ICP's constant-velocity model: scan k moves as from pose k-1 to pose k over their stamps' interval; its
    poses are the sensor frame of a scan's last firing (kiss-icp deskews to the end of the scan), so the scan is
    deskewed into that frame. Scan 0 waits for scan 1 and takes its motion. Scans without times are left as
    they are (KISS-ICP registers them undeskewed too). Each scan is checked once, here, for both.
    """
    from sgmos_tools.geometry.deskew import twist_between

    held: tuple[Scan, ScanCheck, str | None] | None = None  # scan 0, until scan 1's pose gives it a motion
    prev: Scan | None = None
    for k, scan in enumerate(scans):
        checked = _checked(scan, sensor, path)
        odom.register(checked[0].points, checked[0].point_times)
        twist = None
        if k > 0 and prev is not None and scan.stamp > prev.stamp:
            twist = twist_between(odom.poses[k - 1], odom.poses[k], scan.stamp - prev.stamp)
        if held is not None:
            yield _Planned(held[0], twist if held[0].point_times is not None else None, True, held)
            held = None
        prev = scan
        if k == 0:
            held = checked
            continue
        yield _Planned(checked[0], twist if checked[0].point_times is not None else None, True, checked)
    if held is not None:
        yield _Planned(held[0], None, True, held)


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
    open_kw = {"topic": topic, "frames": frames, "time_source": time_source, "poses_topic": poses_topic}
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
