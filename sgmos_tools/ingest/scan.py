"""One scan's way into a store: its checks and point times (:func:`checked_scan`), its driver rings as laser ids,
then its deskew, projection and files (:func:`write_scan`). The sequence around it (reading, resume, threads,
odometry, the manifest) is pipelines/preprocess.py; the twists come from :mod:`sgmos_tools.ingest.deskew_plan`."""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..errors import InputError
from ..io.source import Scan
from ..projection import project
from ..sensors.model import Sensor
from ..store.writer import StoreWriter
from .point_times import MAX_SWEEP_S, sanitize_point_times
from .scan_checks import MAX_COORD_M, MIN_POINTS, RANGE_MARGIN, ScanCheck, check_scan

RING_AGREEMENT = 0.5  # share of points whose ring row lies within 2 rows of the nearest beam, below: ring ignored


class CheckedScan(NamedTuple):
    """A scan as the checks leave it (degenerate points dropped, times usable or None), what the checks found, and
    the problem found in its point times (None: none)."""

    scan: Scan
    check: ScanCheck
    time_problem: str | None


class WrittenScan(NamedTuple):
    """What storing one scan gives back to the sequence: its range image (for the statistics), whether it was
    deskewed, and whether its ring field was ignored for not fitting the sensor's beams."""

    image: np.ndarray
    deskewed: bool
    ring_ignored: bool


def scan_check_params() -> dict[str, Any]:
    """The check thresholds a store records in its parameters: a store written with other ones holds other points,
    so a resume must not mix the two."""
    params: dict[str, Any] = {"min_points": MIN_POINTS, "max_coord_m": MAX_COORD_M, "range_margin": RANGE_MARGIN}
    params["max_sweep_s"] = MAX_SWEEP_S
    return params


def checked_scan(scan: Scan, sensor: Sensor, path: Path | None = None) -> CheckedScan:
    """The scan without its degenerate points (scan_checks) and with usable point times or none (point_times).

    The returned scan's ``point_times`` are relative to its stamp as the source gave them (repaired ones from
    the first firing, shifted back when that offset is plausible); the problem found in the times, if any.
    Raises InputError (naming ``path``) when the scan's labels do not match its points.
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
        assert times is not None  # sanitize_point_times repairs only times it was given
        first = float(np.min(times))
        clean = clean + (first if abs(first) <= MAX_SWEEP_S else 0.0)
    elif clean is not None:
        clean = np.asarray(times, dtype=np.float64)
    out = Scan(scan.name, pts, scan.stamp, labels=labels, point_times=clean, ring=ring, ring_order=scan.ring_order)
    return CheckedScan(out, check, problem)


def laser_ids(scan: Scan, sensor: Sensor, points: np.ndarray) -> tuple[np.ndarray | None, bool]:
    """(the scan's driver rings as the laser ids the beam-aware projection takes its rows from, or None; whether
    rings were ignored because their numbering does not fit the sensor's beams, e.g. another driver's)."""
    if scan.ring is None or sensor.beams is None or sensor.projection != "beams" or points.shape[0] == 0:
        return None, False
    from ..io.ros.point_layouts import ring_to_laser

    laser = ring_to_laser(scan.ring, scan.ring_order, sensor.beams)
    pick = np.linspace(0, points.shape[0] - 1, min(points.shape[0], 2000)).astype(np.int64)
    near, by_ring = project(points[pick], sensor).row, project(points[pick], sensor, ring=laser[pick]).row
    ok = (near >= 0) & (by_ring >= 0)
    if ok.any() and np.mean(np.abs(near[ok] - by_ring[ok]) <= 2) < RING_AGREEMENT:
        return None, True
    return laser, False


def write_scan(
    checked: CheckedScan,
    writer: StoreWriter,
    sensor: Sensor,
    *,
    twist: np.ndarray | None = None,
    to_end: bool = False,
) -> WrittenScan:
    """Deskew one checked scan by ``twist`` (None: leave it; ``to_end``: into its last firing's frame, as KISS-ICP
    poses are, else its first's), project it and write its files through ``writer``.

    Only checked times deskew (issue 10): a scan whose times were dropped is stored as it is. A deskewed scan keeps
    its points as the sensor gave them beside the deskewed ones. Safe on a worker thread (the kernels release the
    GIL, and each scan writes only its own files).
    """
    scan, check = checked.scan, checked.check
    points, raw = scan.points, None
    deskewed = twist is not None and scan.point_times is not None
    if twist is not None and scan.point_times is not None:
        from ..geometry.deskew import deskew as deskew_points

        ref = float(np.max(scan.point_times)) if to_end else 0.0
        points, raw = deskew_points(scan.points, scan.point_times, twist, reference=ref), scan.points
    laser, ring_ignored = laser_ids(scan, sensor, points)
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
    return WrittenScan(proj.image, deskewed, ring_ignored)
