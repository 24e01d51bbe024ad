"""The twist each scan of a sequence is deskewed by before projection: from poses known beforehand
(:func:`deskew_plan`) or from KISS-ICP's own motion estimate as it registers the scans (:func:`kiss_deskew_plan`)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..io.source import Scan
from ..sensors.model import Sensor
from .scan import CheckedScan, checked_scan

if TYPE_CHECKING:
    from .odometry import KissOdometry


class Planned(NamedTuple):
    """One scan as a deskew plan hands it to projection: the twist to deskew it by (None: leave it), whether into
    its last firing's frame (KISS-ICP poses) rather than its first, and its checks when the plan already ran them."""

    scan: Scan
    twist: np.ndarray | None = None
    to_end: bool = False
    checked: CheckedScan | None = None


def deskew_plan(scans: Iterator[Scan], poses: np.ndarray | None) -> Iterator[Planned]:
    """Each scan with the twist to deskew it by (None: leave it), from the poses known before projection.

    Scan k moves as from pose k-1 to pose k over their stamps' interval (constant velocity, as KISS-ICP assumes);
    scan 0 uses poses 0 and 1 over its own time span. Scans without per-point times are left as they are.
    """
    from ..geometry.deskew import twist_between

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
        yield Planned(scan, twist)


def kiss_deskew_plan(scans: Iterator[Scan], sensor: Sensor, odom: KissOdometry, path: Path) -> Iterator[Planned]:
    """Each scan registered with KISS-ICP first, then with the twist of its estimated motion (None: leave it).

    KISS-ICP's constant-velocity model: scan k moves as from pose k-1 to pose k over their stamps' interval; its
    poses are the sensor frame of a scan's last firing (kiss-icp deskews to the end of the scan), so the scan is
    deskewed into that frame. Scan 0 waits for scan 1 and takes its motion. Scans without times are left as
    they are (KISS-ICP registers them undeskewed too). Each scan is checked once, here, for both.
    """
    from ..geometry.deskew import twist_between

    held: CheckedScan | None = None  # scan 0, until scan 1's pose gives it a motion
    prev: Scan | None = None
    for k, scan in enumerate(scans):
        checked = checked_scan(scan, sensor, path)
        odom.register(checked.scan.points, checked.scan.point_times)
        twist = None
        if k > 0 and prev is not None and scan.stamp > prev.stamp:
            twist = twist_between(odom.poses[k - 1], odom.poses[k], scan.stamp - prev.stamp)
        if held is not None:
            yield Planned(held.scan, twist if held.scan.point_times is not None else None, True, held)
            held = None
        prev = scan
        if k == 0:
            held = checked
            continue
        yield Planned(checked.scan, twist if checked.scan.point_times is not None else None, True, checked)
    if held is not None:
        yield Planned(held.scan, None, True, held)
