"""A spinning LiDAR as a range image (:class:`Sensor`): its geometry and its input normalisation."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from ..errors import ConfigError
from .beam_table import BeamTable

# Per-channel (range, x, y, z, intensity) statistics of SemanticKITTI (method.md, section 2).
KITTI_MEANS = (12.12, 10.88, 0.23, -1.04, 0.21)
KITTI_STDS = (12.32, 11.47, 6.91, 0.86, 0.16)


PROJECTIONS = ("uniform", "beams")


@dataclass(frozen=True)
class Sensor:
    """A spinning LiDAR as a range image: H rows over [fov_down, fov_up] degrees, W columns over 360 degrees.

    ``beams``, when given, is the sensor's beam table (per-beam elevation and azimuth offset, Ouster stagger);
    ``projection`` picks the range image: 'uniform' (rows spread evenly over the field of view, the paper's
    projection) or 'beams' (a row per beam, the column from the firing azimuth; needs ``beams``).
    """

    name: str
    H: int
    W: int
    fov_up: float
    fov_down: float
    min_range: float = 0.0
    max_range: float = 120.0
    means: tuple[float, float, float, float, float] = KITTI_MEANS
    stds: tuple[float, float, float, float, float] = KITTI_STDS
    description: str = field(default="", compare=False)
    beams: BeamTable | None = None
    projection: str = "uniform"

    def __post_init__(self) -> None:
        if self.projection not in PROJECTIONS:
            raise ConfigError(f"sensor {self.name!r}: projection must be one of {', '.join(PROJECTIONS)}")
        if self.beams is not None and self.beams.beams != self.H:
            raise ConfigError(f"sensor {self.name!r}: {self.beams.beams} beams in the table but H={self.H} rows")
        if self.projection == "beams" and self.beams is None:
            raise ConfigError(f"sensor {self.name!r}: projection 'beams' needs a beam table")
        # a beam table fixes the rows (a Pandar40P has 40); the network checks its own size needs (sgmos.py)
        if self.H <= 0 or self.W <= 0 or (self.H % 16 and self.beams is None) or self.W % 16:
            raise ConfigError(
                f"sensor {self.name!r}: rows H={self.H} and columns W={self.W} must be positive multiples of 16"
            )
        if not self.fov_up > self.fov_down:
            raise ConfigError(f"sensor {self.name!r}: fov_up ({self.fov_up}) must exceed fov_down ({self.fov_down})")
        if not 0.0 <= self.min_range < self.max_range:
            raise ConfigError(f"sensor {self.name!r}: need 0 <= min_range < max_range")
        if len(self.means) != 5 or len(self.stds) != 5 or any(s <= 0 for s in self.stds):
            raise ConfigError(f"sensor {self.name!r}: means and stds need 5 values each, stds positive")
        object.__setattr__(self, "means", tuple(float(m) for m in self.means))
        object.__setattr__(self, "stds", tuple(float(s) for s in self.stds))

    @property
    def fov(self) -> float:
        """Vertical field of view in degrees."""
        return self.fov_up - self.fov_down

    @property
    def fov_up_rad(self) -> float:
        return math.radians(self.fov_up)

    @property
    def fov_down_rad(self) -> float:
        return math.radians(self.fov_down)

    @property
    def fov_rad(self) -> float:
        return math.radians(self.fov)

    def with_resolution(self, H: int | None = None, W: int | None = None) -> Sensor:
        """The same sensor at another image size (e.g. 64 x 512 for quick work)."""
        H2, W2 = H or self.H, W or self.W
        if self.beams is not None and H2 != self.H:
            raise ConfigError(f"sensor {self.name!r} has a {self.H}-beam table: its rows cannot change")
        if self.beams is not None and self.beams.staggered and W2 != self.W and self.projection == "beams":
            raise ConfigError(f"sensor {self.name!r}: its pixel shift is for {self.W} columns; columns cannot change")
        return replace(self, H=H2, W=W2, name=self.name if (H2, W2) == (self.H, self.W) else f"{self.name}@{H2}x{W2}")

    def with_projection(self, projection: str) -> Sensor:
        """The same sensor with the other range-image layout ('uniform' or 'beams')."""
        if projection == self.projection:
            return self
        return replace(self, projection=projection, name=f"{self.name.split('~')[0]}~{projection}")

    def with_stats(self, means: tuple[float, ...], stds: tuple[float, ...]) -> Sensor:
        """The same sensor with its own normalisation statistics."""
        return replace(self, means=tuple(means), stds=tuple(stds))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able keys; a sensor without beams keeps the keys (and digests) it always had."""
        d = asdict(self)
        d["means"], d["stds"] = list(self.means), list(self.stds)
        if self.beams is None:
            del d["beams"]
        else:
            d["beams"] = self.beams.to_dict()
        if self.projection == "uniform":
            del d["projection"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Sensor:
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"unknown sensor keys: {', '.join(sorted(unknown))}")
        missing = {"name", "H", "W", "fov_up", "fov_down"} - set(d)
        if missing:
            raise ConfigError(f"sensor definition lacks: {', '.join(sorted(missing))}")
        try:
            kw = dict(d)
            for k in ("H", "W"):
                kw[k] = int(kw[k])
            for k in ("fov_up", "fov_down", "min_range", "max_range"):
                if k in kw:
                    kw[k] = float(kw[k])
            for k in ("means", "stds"):
                if k in kw:
                    kw[k] = tuple(float(v) for v in kw[k])
            if kw.get("beams") is not None:
                if not isinstance(kw["beams"], dict):
                    raise ConfigError("bad sensor definition: beams must be a table of keys")
                kw["beams"] = BeamTable.from_dict(kw["beams"])
            return cls(**kw)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"bad sensor definition: {e}") from None
