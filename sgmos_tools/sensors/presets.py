"""The built-in sensors by name (uniform and published beam tables), and :func:`get_sensor`, the one way in."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from .files import load_sensor_file
from .model import Sensor
from .thinned import THIN_NAME, thinned_sensor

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
    """The presets with published beam tables (sensors/published.py), projected by beams."""
    from .published import published_tables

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
    from .published import PRESET_VENDORS

    if sensor.beams is None:
        return None
    base = sensor.name.split("~")[0].split("@")[0]
    thin = THIN_NAME.match(base)
    base = thin["base"] if thin else base
    if base in PRESET_VENDORS:
        return PRESET_VENDORS[base]
    return "ouster" if sensor.beams.staggered or sensor.beams.beam_origin_m > 0 else None


def get_sensor(name_or_path: str | Path | Sensor) -> Sensor:
    """A preset by name (hdl64, vlp16, ...; ``NAME-thinK`` for a beam-table preset thinned to every K-th beam),
    or a user sensor from a TOML, YAML or JSON file."""
    if isinstance(name_or_path, Sensor):
        return name_or_path
    key = str(name_or_path)
    if key in PRESETS:
        return PRESETS[key]
    thin = THIN_NAME.match(key)
    if thin and thin["base"] in PRESETS:  # os1-64-beams-thin4: a preset's table, every 4th beam
        return thinned_sensor(PRESETS[thin["base"]], int(thin["step"]))
    path = Path(key)
    if path.suffix.lower() in {".toml", ".yaml", ".yml", ".json"}:
        return load_sensor_file(path)
    raise ConfigError(
        f"unknown sensor {key!r}; presets: {', '.join(PRESETS)} (a *-beams one thinned: NAME-thinK), "
        "or a .toml/.yaml file"
    )
