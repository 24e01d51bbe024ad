"""Guess a log's LiDAR from its points: number of beams and vertical field of view, and the preset that fits.

Beams come from a ``ring`` field when the driver sends one, from the row count of an organised cloud, or else
from the points: within each 1-degree azimuth column the elevations of a spinning LiDAR fall into one cluster per
beam (clusters split at gaps above 0.15 degrees); the 95th percentile of the cluster count over columns is the
estimate (robust to missing returns; KITTI's HDL-64E gives 64-65). The count is snapped to the nearest common
beam count (16, 32, 40, 64, 128).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..io.source import Scan
from .model import Sensor
from .presets import PRESETS

COMMON_BEAMS = (16, 32, 40, 64, 128)


@dataclass(frozen=True)
class SensorEvidence:
    """What the points say about the sensor: beams (raw estimate and snapped), elevation range in degrees."""

    beams_raw: float
    beams: int
    fov_up: float
    fov_down: float
    source: str  # 'ring', 'rows' or 'elevation'


def _elevation(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    xyz = np.asarray(points, dtype=np.float64)[:, :3]
    r_xy = np.hypot(xyz[:, 0], xyz[:, 1])
    keep = np.isfinite(xyz).all(axis=1) & (np.hypot(r_xy, xyz[:, 2]) > 2.0)
    return np.degrees(np.arctan2(xyz[keep, 2], r_xy[keep])), np.degrees(np.arctan2(xyz[keep, 1], xyz[keep, 0]))


def beams_from_elevation(points: np.ndarray, *, column_deg: float = 1.0, gap_deg: float = 0.15) -> float:
    """The per-column elevation-cluster count (see the module docstring); 0 for an empty cloud."""
    el, az = _elevation(points)
    if el.size == 0:
        return 0.0
    col = ((az + 180.0) // column_deg).astype(np.int64)
    order = np.lexsort((el, col))
    c, e = col[order], el[order]
    new = np.ones(e.size, dtype=bool)
    new[1:] = (c[1:] != c[:-1]) | (np.diff(e) > gap_deg)
    counts = np.bincount(c, weights=new.astype(np.float64))
    counts = counts[counts > 0]
    return float(np.percentile(counts, 95))


def snap_beams(raw: float) -> int:
    """Nearest common beam count (in ratio), or the rounded estimate far from all of them."""
    if raw <= 0:
        return 0
    best = min(COMMON_BEAMS, key=lambda b: abs(np.log(raw / b)))
    return best if abs(np.log(raw / best)) < np.log(1.25) else round(raw)


def sensor_evidence(points: np.ndarray, *, ring: np.ndarray | None = None, rows: int | None = None) -> SensorEvidence:
    """Beams and elevation range of one cloud (``ring`` or organised ``rows`` win over the point estimate)."""
    el, _ = _elevation(points)
    up, down = (float(np.percentile(el, 99.9)), float(np.percentile(el, 0.1))) if el.size else (0.0, 0.0)
    if ring is not None and ring.size:
        raw, how = float(np.unique(ring).size), "ring"
    elif rows is not None and rows > 1:
        raw, how = float(rows), "rows"
    else:
        raw, how = beams_from_elevation(points), "elevation"
    return SensorEvidence(raw, snap_beams(raw) if how == "elevation" else round(raw), up, down, how)


def suggest_preset(beams: int, fov_up: float, fov_down: float) -> str | None:
    """The preset with that many rows whose field of view best matches, or None when no preset has the rows."""
    candidates = [
        s
        for s in PRESETS.values()
        if beams == s.H and "@" not in s.name and s.name != "hdl64-512" and s.beams is None  # tables: not guessed
    ]
    if not candidates:
        return None
    return min(candidates, key=lambda s: abs(s.fov_up - fov_up) + abs(s.fov_down - fov_down)).name


def guess_sensor(points_or_scans: np.ndarray | Scan | Iterable[Scan | np.ndarray]) -> tuple[int, str | None]:
    """(beams, preset name or None) from an (N, >=3) cloud, a Scan, or several of either (median of scans)."""
    items = [points_or_scans] if isinstance(points_or_scans, np.ndarray | Scan) else list(points_or_scans)
    ev = [sensor_evidence(i.points if isinstance(i, Scan) else i) for i in items]
    ev = [e for e in ev if e.beams > 0]
    if not ev:
        return 0, None
    beams = snap_beams(float(np.median([e.beams_raw for e in ev])))
    up, down = float(np.median([e.fov_up for e in ev])), float(np.median([e.fov_down for e in ev]))
    return beams, suggest_preset(beams, up, down)


def fit_warnings(ev: SensorEvidence, sensor: Sensor) -> list[str]:
    """Warnings when the data does not fit ``sensor`` (rows vs beams, field of view)."""
    out = []
    preset = suggest_preset(ev.beams, ev.fov_up, ev.fov_down)
    hint = f"; try --sensor {preset}" if preset and preset != sensor.name else ""
    if ev.beams and (1.5 * ev.beams < sensor.H or ev.beams / 1.5 > sensor.H):
        effect = "rows will stay empty" if ev.beams < sensor.H else "several beams will share a row"
        out.append(
            f"the data looks like a {ev.beams}-beam LiDAR (from {ev.source}) but sensor {sensor.name!r} has "
            f"{sensor.H} rows: {effect}{hint}"
        )
    if ev.fov_up > sensor.fov_up + 2.0 or ev.fov_down < sensor.fov_down - 2.0:
        out.append(
            f"points span {ev.fov_down:.1f} to {ev.fov_up:.1f} degrees elevation, outside sensor {sensor.name!r}'s "
            f"{sensor.fov_down:g} to {sensor.fov_up:g}{hint}"
        )
    return out
