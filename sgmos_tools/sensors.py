"""LiDAR sensor models: the range-image geometry and input normalisation of each supported sensor."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from .beam_table import BeamTable
from .errors import ConfigError, InputError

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


PRESETS: dict[str, Sensor] = {
    s.name: s
    for s in (
        Sensor(
            "hdl64",
            64,
            2048,
            3.0,
            -25.0,
            0.0,
            120.0,
            description="Velodyne HDL-64E (KITTI), the paper's size",
        ),
        Sensor(
            "hdl64-512",
            64,
            512,
            3.0,
            -25.0,
            0.0,
            120.0,
            description="HDL-64E at 64 x 512, for quick CPU work",
        ),
        Sensor("vlp16", 16, 1024, 15.0, -15.0, 0.0, 100.0, description="Velodyne VLP-16 (Puck)"),
        Sensor("vlp32", 32, 2048, 15.0, -25.0, 0.0, 200.0, description="Velodyne VLP-32C"),
        Sensor("os1-64", 64, 1024, 22.5, -22.5, 0.0, 120.0, description="Ouster OS1-64"),
        Sensor("os1-128", 128, 1024, 22.5, -22.5, 0.0, 120.0, description="Ouster OS1-128"),
    )
}


def _beam_presets() -> dict[str, Sensor]:
    """The presets with published beam tables (beam_presets.py), projected by beams."""
    from .beam_presets import published_tables

    out = {}
    for name, (table, W, max_range, description) in published_tables().items():
        up, down = table.fov()
        out[name] = Sensor(
            name, table.beams, W, up, down, 0.0, max_range, description=description, beams=table, projection="beams"
        )
    return out


PRESETS.update(_beam_presets())


def sensor_vendor(sensor: Sensor) -> str | None:
    """'velodyne', 'ouster' or 'hesai': whose driver conventions the sensor's logs follow; None when unknown.

    A preset says it by name (beam_presets.PRESET_VENDORS); a table with Ouster's stagger or beam origin (an
    Ouster metadata JSON) is Ouster; uniform sensors and other user tables are unknown.
    """
    from .beam_presets import PRESET_VENDORS

    if sensor.beams is None:
        return None
    base = sensor.name.split("~")[0].split("@")[0]
    if base in PRESET_VENDORS:
        return PRESET_VENDORS[base]
    return "ouster" if sensor.beams.staggered or sensor.beams.beam_origin_m > 0 else None


def get_sensor(name_or_path: str | Path | Sensor) -> Sensor:
    """A preset by name (hdl64, vlp16, ...), or a user sensor from a TOML, YAML or JSON file."""
    if isinstance(name_or_path, Sensor):
        return name_or_path
    key = str(name_or_path)
    if key in PRESETS:
        return PRESETS[key]
    path = Path(key)
    if path.suffix.lower() in {".toml", ".yaml", ".yml", ".json"}:
        return load_sensor_file(path)
    raise ConfigError(f"unknown sensor {key!r}; presets: {', '.join(PRESETS)}, or a .toml/.yaml file")


def load_sensor_file(path: Path) -> Sensor:
    """Read a user-defined sensor (keys name, H, W, fov_up, fov_down, ...) or an Ouster metadata JSON."""
    if not path.is_file():
        raise InputError(path, "sensor file not found")
    text = path.read_text()
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as e:  # parser errors differ per format; all mean the same to the user
        raise InputError(path, f"cannot parse sensor file: {e}".splitlines()[0]) from None
    from .io.ouster_meta import is_ouster_metadata, sensor_from_ouster

    if is_ouster_metadata(data):
        return sensor_from_ouster(data, path)
    if isinstance(data, dict) and "sensor" in data and isinstance(data["sensor"], dict):
        data = data["sensor"]
    if not isinstance(data, dict):
        raise InputError(path, "sensor file must hold a table of keys")
    data.setdefault("name", path.stem)
    try:
        return Sensor.from_dict(data)
    except ConfigError as e:
        raise InputError(path, str(e)) from None
