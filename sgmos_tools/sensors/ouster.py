"""Ouster sensor metadata JSON (as the Ouster SDK / driver writes it) -> a Sensor with its beam table.

Two firmware layouts are read: the flat one of firmware 2.x "legacy" files (``beam_altitude_angles`` at the top,
``data_format``, ``lidar_mode``, ``lidar_to_sensor_transform``) and the nested one of firmware >= 2.1 / 3.x
(``beam_intrinsics``, ``lidar_data_format``, ``config_params``, ``lidar_intrinsics``, ``sensor_info``). Files
without ``pixel_shift_by_row`` (firmware 1.x) are refused: their stagger is not recorded.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..errors import ConfigError, InputError
from .model import Sensor
from .published import ouster_table


def is_ouster_metadata(data: Any) -> bool:
    """Whether a parsed JSON document looks like Ouster sensor metadata."""
    if not isinstance(data, dict):
        return False
    return "beam_altitude_angles" in data or isinstance(data.get("beam_intrinsics"), dict)


def _numbers(path: Path, value: Any, what: str, n: int | None = None) -> list[float]:
    if not isinstance(value, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise InputError(path, f"Ouster metadata: {what} must be a list of numbers")
    out = [float(v) for v in value]
    if not all(math.isfinite(v) for v in out):
        raise InputError(path, f"Ouster metadata: {what} holds a non-finite value")
    if n is not None and len(out) != n:
        raise InputError(path, f"Ouster metadata: {what} has {len(out)} values, expected {n}")
    return out


def sensor_from_ouster(data: dict[str, Any], path: Path, *, max_range: float = 300.0) -> Sensor:
    """The Sensor (projection 'beams', destaggered) an Ouster metadata document describes (returns reach 300 m)."""
    beams = data.get("beam_intrinsics", data)
    fmt = data.get("lidar_data_format", data.get("data_format"))
    if not isinstance(beams, dict):
        raise InputError(path, "Ouster metadata: beam_intrinsics must be a table")
    if not isinstance(fmt, dict):
        raise InputError(path, "Ouster metadata: no data_format / lidar_data_format (firmware 1.x is not supported)")
    try:
        H = int(fmt["pixels_per_column"])
        W = int(fmt["columns_per_frame"])
    except (KeyError, TypeError, ValueError):
        raise InputError(path, "Ouster metadata: pixels_per_column and columns_per_frame are needed") from None
    alt = _numbers(path, beams.get("beam_altitude_angles"), "beam_altitude_angles", H)
    az = _numbers(path, beams.get("beam_azimuth_angles"), "beam_azimuth_angles", H)
    if "pixel_shift_by_row" not in fmt:
        raise InputError(path, "Ouster metadata: no pixel_shift_by_row, the stagger is unknown")
    shift = [int(v) for v in _numbers(path, fmt["pixel_shift_by_row"], "pixel_shift_by_row", H)]
    n_mm = beams.get("lidar_origin_to_beam_origin_mm")
    if n_mm is None and isinstance(beams.get("beam_to_lidar_transform"), list):
        n_mm = _numbers(path, beams["beam_to_lidar_transform"], "beam_to_lidar_transform", 16)[3]
    n_mm = float(n_mm or 0.0)
    intr = data.get("lidar_intrinsics", data)
    T = intr.get("lidar_to_sensor_transform") if isinstance(intr, dict) else None
    T = _numbers(path, T, "lidar_to_sensor_transform", 16) if T is not None else [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0]
    if abs(T[0] + 1) > 1e-6 or abs(T[5] + 1) > 1e-6 or abs(T[10] - 1) > 1e-6 or abs(T[3]) + abs(T[7]) > 1e-6:
        raise InputError(
            path, "Ouster metadata: only the standard lidar_to_sensor_transform (yaw 180, z offset) is read"
        )
    window = fmt.get("column_window", [0, W - 1])
    if list(window) != [0, W - 1]:
        raise InputError(path, f"Ouster metadata: column_window {window} is not the full turn (not supported)")
    info = data.get("sensor_info", data)
    product = str(info.get("prod_line", "ouster")) if isinstance(info, dict) else "ouster"
    mode = data.get("config_params", data).get("lidar_mode", f"{W}x10")
    try:
        table = ouster_table(tuple(alt), tuple(az), tuple(shift), n_mm, T[11], f"{path.name} ({product}, {mode})")
        up, down = table.fov()
        return Sensor(
            path.stem,
            H,
            W,
            up,
            down,
            0.0,
            max_range,
            description=f"{product} {mode} from {path.name}",
            beams=table,
            projection="beams",
        )
    except ConfigError as e:
        raise InputError(path, f"Ouster metadata: {e}") from None


def load_ouster_metadata(path: str | Path) -> Sensor:
    """Read an Ouster metadata JSON file into a Sensor."""
    p = Path(path)
    if not p.is_file():
        raise InputError(p, "sensor file not found")
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(p, f"cannot parse sensor file: {e}") from None
    if not is_ouster_metadata(data):
        raise InputError(p, "not Ouster sensor metadata (no beam_altitude_angles)")
    return sensor_from_ouster(data, p)
