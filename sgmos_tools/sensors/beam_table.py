"""A spinning LiDAR's beams: per-beam elevation and azimuth offset, firing time, Ouster beam origin and stagger.

Conventions (sensor frame, x forward, y left, z up, angles in degrees): row 0 is the highest beam and rows go
down; a beam fired at yaw psi returns a point at yaw ``psi + azimuth[row]`` (counter-clockwise positive), so the
firing yaw is the point's yaw corrected by that offset. ``ring_to_row`` maps the driver's ring / laser id to a
row (Velodyne and Hesai number their lasers out of elevation order). ``pixel_shift`` is Ouster's
``pixel_shift_by_row``: the destaggered column of a measurement is ``(firing column + shift[row]) mod W``.
``beam_origin_m`` is Ouster's ``lidar_origin_to_beam_origin_mm`` (in metres) and ``lidar_z_m`` the height of the
lidar origin in the sensor frame (the z of Ouster's ``lidar_to_sensor_transform``, in metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class BeamTable:
    """Per-row beam geometry of a sensor (see the module docstring for conventions)."""

    elevation: tuple[float, ...]
    azimuth: tuple[float, ...] = ()
    ring_to_row: tuple[int, ...] = ()
    pixel_shift: tuple[int, ...] = ()
    beam_origin_m: float = 0.0
    lidar_z_m: float = 0.0
    time_offset_s: tuple[float, ...] = ()
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        n = len(self.elevation)
        el = np.asarray(self.elevation, dtype=np.float64)
        if n < 2 or not np.all(np.isfinite(el)) or np.any(np.diff(el) >= 0):
            raise ConfigError("beam table: need at least 2 finite elevations, strictly descending (top row first)")
        for name, vals in (("azimuth", self.azimuth), ("pixel_shift", self.pixel_shift)):
            if vals and len(vals) != n:
                raise ConfigError(f"beam table: {name} has {len(vals)} values for {n} beams")
        if self.time_offset_s and len(self.time_offset_s) != n:
            raise ConfigError(f"beam table: time_offset_s has {len(self.time_offset_s)} values for {n} beams")
        if self.ring_to_row and sorted(self.ring_to_row) != list(range(n)):
            raise ConfigError(f"beam table: ring_to_row must be a permutation of 0..{n - 1}")
        if not (math.isfinite(self.beam_origin_m) and 0.0 <= self.beam_origin_m < 1.0):
            raise ConfigError("beam table: beam_origin_m must be in [0, 1) metres")
        if not math.isfinite(self.lidar_z_m):
            raise ConfigError("beam table: lidar_z_m must be finite")
        object.__setattr__(self, "elevation", tuple(float(v) for v in self.elevation))
        object.__setattr__(self, "azimuth", tuple(float(v) for v in self.azimuth))
        object.__setattr__(self, "ring_to_row", tuple(int(v) for v in self.ring_to_row))
        object.__setattr__(self, "pixel_shift", tuple(int(v) for v in self.pixel_shift))
        object.__setattr__(self, "time_offset_s", tuple(float(v) for v in self.time_offset_s))

    @property
    def beams(self) -> int:
        return len(self.elevation)

    @property
    def staggered(self) -> bool:
        """Whether the table carries a non-zero Ouster pixel shift."""
        return any(self.pixel_shift)

    def arrays(self) -> dict[str, np.ndarray]:
        """The float64 / int64 arrays the projection formula reads (radians; missing tables as zeros)."""
        n = self.beams
        el = np.radians(np.asarray(self.elevation, dtype=np.float64))
        asc = el[::-1]
        return {
            "elevation": el,
            "boundaries": 0.5 * (asc[1:] + asc[:-1]),  # ascending: nearest beam = H - 1 - searchsorted
            "azimuth": np.radians(np.asarray(self.azimuth or (0.0,) * n, dtype=np.float64)),
            "shift": np.asarray(self.pixel_shift or (0,) * n, dtype=np.int64),
            "ring_to_row": np.asarray(self.ring_to_row or tuple(range(n)), dtype=np.int64),
        }

    def fov(self) -> tuple[float, float]:
        """(fov_up, fov_down) in degrees covering every beam with half a mean beam spacing to spare."""
        half = 0.5 * (self.elevation[0] - self.elevation[-1]) / (self.beams - 1)
        return round(self.elevation[0] + half, 4), round(self.elevation[-1] - half, 4)

    def to_dict(self) -> dict[str, Any]:
        return {
            "elevation": list(self.elevation),
            "azimuth": list(self.azimuth),
            "ring_to_row": list(self.ring_to_row),
            "pixel_shift": list(self.pixel_shift),
            "beam_origin_m": self.beam_origin_m,
            "lidar_z_m": self.lidar_z_m,
            "time_offset_s": list(self.time_offset_s),
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BeamTable:
        known = set(cls.__dataclass_fields__)
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"unknown beam table keys: {', '.join(sorted(unknown))}")
        if "elevation" not in d:
            raise ConfigError("beam table lacks: elevation")
        try:
            kw: dict[str, Any] = {}
            for k in ("elevation", "azimuth", "time_offset_s"):
                if k in d:
                    kw[k] = tuple(float(v) for v in d[k])
            for k in ("ring_to_row", "pixel_shift"):
                if k in d:
                    kw[k] = tuple(int(v) for v in d[k])
            for k in ("beam_origin_m", "lidar_z_m"):
                if k in d:
                    kw[k] = float(d[k])
            if "source" in d:
                kw["source"] = str(d["source"])
            return cls(**kw)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"bad beam table: {e}") from None


def from_laser_order(
    elevation_by_laser: tuple[float, ...] | list[float],
    azimuth_by_laser: tuple[float, ...] | list[float] | None = None,
    time_by_laser: tuple[float, ...] | list[float] | None = None,
    **kw: Any,
) -> BeamTable:
    """A table from a driver's per-laser lists (laser id order): rows sorted top-down, ring_to_row recorded."""
    el = np.asarray(elevation_by_laser, dtype=np.float64)
    order = np.argsort(-el, kind="stable")  # row -> laser
    ring_to_row = np.empty(el.size, dtype=np.int64)
    ring_to_row[order] = np.arange(el.size)
    az = () if azimuth_by_laser is None else tuple(float(azimuth_by_laser[i]) for i in order)
    tt = () if time_by_laser is None else tuple(float(time_by_laser[i]) for i in order)
    return BeamTable(tuple(float(v) for v in el[order]), az, tuple(int(r) for r in ring_to_row), time_offset_s=tt, **kw)
