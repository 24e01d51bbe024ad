"""The per-point fields each LiDAR driver family writes into a PointCloud2, and how its ``ring`` numbers beams.

- Velodyne (ros-drivers/velodyne, PointXYZIRT): float32 x, y, z, intensity, uint16 ``ring``, float32 ``time``
  (seconds from the header stamp, the scan's first firing). The driver's calibration numbers rings by elevation
  from the lowest beam up (calibration.cc), not by laser id.
- Ouster (ouster-ros): float32 x, y, z, intensity, uint32 ``t`` (nanoseconds from the header stamp, the first
  column), uint16 ``reflectivity``, uint16 ``ring`` (the beam's row, top beam first), uint32 ``range`` (mm).
- Hesai (HesaiLidar_General_ROS, PointXYZIT): float32 x, y, z, intensity, float64 ``timestamp`` (absolute UNIX
  seconds), uint16 ``ring`` (the laser line, i.e. the laser id).

The simulator writes these (:func:`driver_columns`); the reader recognises them by their fields
(:func:`ring_order`) and turns a ring into the laser id the projection's ``ring_to_row`` expects
(:func:`ring_to_laser`). A cloud of no known layout keeps the old reading: ring = laser id.
"""

from __future__ import annotations

import numpy as np

from ...sensors.beam_table import BeamTable

LAYOUTS = ("generic", "velodyne", "ouster", "hesai")
# what a ring counts: the laser id (Hesai, unknown layouts), the row top-down (Ouster), the elevation rank from
# the lowest beam (Velodyne's ROS driver)
RING_ORDERS = ("laser", "row", "ascending")
_ORDER_OF = {"velodyne": "ascending", "ouster": "row", "hesai": "laser"}
# driver-style simulated logs carry UNIX-like stamps as real logs do (Hesai's absolute times need them)
LOG_EPOCH_S = 1_700_000_000.0


def _laser_of_row(table: BeamTable) -> np.ndarray:
    return np.argsort(np.asarray(table.ring_to_row or range(table.beams)), kind="stable")


def driver_ring(layout: str, rows: np.ndarray, table: BeamTable) -> np.ndarray:
    """The uint16 ``ring`` a ``layout`` driver writes for points of beam rows ``rows`` (row 0 the top beam)."""
    rows = np.asarray(rows, dtype=np.int64)
    if layout == "velodyne":
        ring = table.beams - 1 - rows
    elif layout == "ouster":
        ring = rows
    elif layout == "hesai":
        ring = _laser_of_row(table)[rows]
    else:
        raise ValueError(f"layout {layout!r} numbers no rings")
    return ring.astype(np.uint16)


def driver_columns(
    layout: str,
    points: np.ndarray,
    times: np.ndarray | None,
    ring: np.ndarray,
    header_s: float,
    labels: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The PointCloud2 columns of ``layout``; ``times`` in seconds from ``header_s`` (the first firing, >= 0),
    None for a scan without per-point times (no time field: nothing to deskew with)."""
    pts = np.asarray(points, dtype=np.float32)
    t = None if times is None else np.asarray(times, dtype=np.float64)
    if t is not None and t.size and t.min() < 0:
        raise ValueError("driver point times count from the header stamp: none may be negative")
    cols: dict[str, np.ndarray] = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2], "intensity": pts[:, 3]}
    ring = np.asarray(ring, dtype=np.uint16)
    if layout == "velodyne":
        cols["ring"] = ring
        if t is not None:
            cols["time"] = t.astype(np.float32)
    elif layout == "ouster":
        if t is not None:
            cols["t"] = np.round(t * 1e9).astype(np.uint32)
        cols["reflectivity"] = np.round(np.clip(pts[:, 3], 0.0, 1.0) * 255.0).astype(np.uint16)
        cols["ring"] = ring
        cols["range"] = np.round(np.linalg.norm(pts[:, :3].astype(np.float64), axis=1) * 1000.0).astype(np.uint32)
    elif layout == "hesai":
        if t is not None:
            cols["timestamp"] = header_s + t
        cols["ring"] = ring
    else:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS[1:])}, not {layout!r}")
    if labels is not None:
        cols["label"] = np.asarray(labels, dtype=np.uint32)
    return cols


def layout_of(fields: dict[str, str]) -> str:
    """The driver layout of a cloud from its field names -> numpy dtype kinds+sizes ('f4', 'u4', ...)."""
    if "ring" not in fields:
        return "generic"
    if fields.get("time") == "f4" and "t" not in fields:
        return "velodyne"
    if fields.get("t") == "u4":
        return "ouster"
    if fields.get("timestamp") == "f8":
        return "hesai"
    if fields.get("range") == "u4" and "reflectivity" in fields:
        return "ouster"  # ouster-ros without the time field
    return "generic"


def ring_order(fields: dict[str, str]) -> str:
    """What the cloud's ``ring`` counts (one of RING_ORDERS), from its layout."""
    return _ORDER_OF.get(layout_of(fields), "laser")


def ring_to_laser(ring: np.ndarray, order: str, table: BeamTable) -> np.ndarray:
    """Driver rings -> the table's laser ids (int64; -1 where the ring is not one of the table's beams)."""
    r = np.asarray(ring, dtype=np.float64)
    H = table.beams
    ok = np.isfinite(r) & (r >= 0) & (r < H) & (r == np.floor(np.where(np.isfinite(r), r, 0.0)))
    idx = np.where(ok, r, 0.0).astype(np.int64)
    if order == "row":
        out = _laser_of_row(table)[idx]
    elif order == "ascending":
        out = _laser_of_row(table)[H - 1 - idx]
    elif order == "laser":
        out = idx
    else:
        raise ValueError(f"ring order must be one of {', '.join(RING_ORDERS)}, not {order!r}")
    return np.where(ok, out, -1)
