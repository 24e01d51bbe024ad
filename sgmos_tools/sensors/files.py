"""User sensors from files: TOML, YAML or JSON keys of :class:`Sensor`, or an Ouster metadata JSON."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from ..errors import ConfigError, InputError
from .model import Sensor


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
    from .ouster import is_ouster_metadata, sensor_from_ouster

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
