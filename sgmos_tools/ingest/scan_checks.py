"""Degenerate scans and points found before projection and odometry, and the one warning per log about them.

A point is dropped when a channel is NaN / Inf, when it sits at (0, 0, 0) (no return), or when it lies beyond
``RANGE_MARGIN`` times the sensor's ``max_range`` or more than ``MAX_COORD_M`` from the sensor on any axis
(corrupt values such as 3e38 m). The margin: a preset's ``max_range`` is where the range image stops, not what
the sensor can return (the real Ouster OS1-128 frames in the test data reach 247 m against the preset's 120 m,
2.06 times); points between the two stay in the store and out of the range image, as the projection decides.
A scan whose remaining points are fewer than ``MIN_POINTS`` or all the same point is emptied: it is stored
with no points and odometry carries the previous motion over it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..sensors.model import Sensor

MIN_POINTS = 100
MAX_COORD_M = 1e4
RANGE_MARGIN = 4.0  # x the sensor's max_range: farther is not a return (see the module docstring)
SAME_POINT_M = 1e-3  # a scan whose points all fit in a box this size is one point repeated

REASONS = ("non-finite", "at the origin", "beyond range")


@dataclass(frozen=True)
class ScanCheck:
    """Which points of a scan to keep (None: all), how many were dropped for each reason, why it was emptied."""

    keep: np.ndarray | None
    dropped: dict[str, int]
    emptied: str | None = None

    @property
    def changed(self) -> bool:
        return self.keep is not None


def check_scan(points: np.ndarray, sensor: Sensor) -> ScanCheck:
    """Check an (N, >=4) scan (x, y, z, intensity) against ``sensor``; see the module docstring."""
    pts = np.asarray(points)
    n = pts.shape[0]
    if n == 0:
        return ScanCheck(None, {}, "no points")
    xyz = pts[:, :3].astype(np.float64)
    finite = np.isfinite(pts[:, :4].astype(np.float64)).all(axis=1)
    origin = finite & (xyz == 0.0).all(axis=1)
    with np.errstate(over="ignore", invalid="ignore"):
        r = np.sqrt(np.einsum("ij,ij->i", xyz, xyz))
        far = finite & ~origin & ((r > RANGE_MARGIN * sensor.max_range) | (np.abs(xyz) > MAX_COORD_M).any(axis=1))
    keep = finite & ~origin & ~far
    dropped = {
        k: int(v)
        for k, v in zip(
            REASONS, (n - np.count_nonzero(finite), np.count_nonzero(origin), np.count_nonzero(far)), strict=True
        )
        if v
    }
    kept = int(np.count_nonzero(keep))
    emptied = None
    if 0 < kept < MIN_POINTS:
        emptied = f"{kept} valid points (fewer than {MIN_POINTS})"
    elif kept and float(np.ptp(xyz[keep], axis=0).max()) < SAME_POINT_M:
        emptied = f"all {kept} points at one place"
    elif kept == 0:
        emptied = "no valid point"
    if emptied is not None:
        return ScanCheck(np.zeros(n, dtype=bool), dropped, emptied)
    return ScanCheck(None if kept == n else keep, dropped, None)


@dataclass
class ScanCheckLog:
    """Per-log tally of :func:`check_scan` and point-time problems, summarised as one warning each."""

    where: str
    scans: int = 0
    points: dict[str, int] = field(default_factory=dict)
    affected: list[str] = field(default_factory=list)
    emptied: list[str] = field(default_factory=list)
    time_problems: dict[str, list[str]] = field(default_factory=dict)
    time_dropped: int = 0

    def add(self, name: str, check: ScanCheck) -> None:
        self.scans += 1
        if check.emptied is not None:
            self.emptied.append(f"{name}: {check.emptied}")
        if check.dropped:
            self.affected.append(name)
            for k, v in check.dropped.items():
                self.points[k] = self.points.get(k, 0) + v

    def add_times(self, name: str, problem: str | None, usable: bool) -> None:
        if problem is not None:
            self.time_problems.setdefault(problem, []).append(name)
            self.time_dropped += not usable

    def warnings(self) -> list[str]:
        """At most one warning about points and scans, one about point times (empty when all was well)."""
        out = []
        if self.affected or self.emptied:
            parts = []
            if self.affected:
                why = ", ".join(f"{k}: {v:,}" for k, v in self.points.items())
                parts.append(
                    f"dropped {sum(self.points.values()):,} points ({why}) in {len(self.affected)} of "
                    f"{self.scans} scans ({_names(self.affected)})"
                )
            if self.emptied:
                parts.append(
                    f"{len(self.emptied)} scans stored empty, odometry carrying the previous motion over them "
                    f"({_names(self.emptied)})"
                )
            out.append(f"{self.where}: " + "; ".join(parts))
        if self.time_problems:
            kinds = "; ".join(f"{p} in {len(v)} ({_names(v)})" for p, v in self.time_problems.items())
            out.append(
                f"{self.where}: point times: {kinds}; deskewing off for {self.time_dropped} of {self.scans} scans"
            )
        return out


def _names(names: list[str], shown: int = 5) -> str:
    more = f", ... {len(names) - shown} more" if len(names) > shown else ""
    return "scans " + ", ".join(names[:shown]) + more
