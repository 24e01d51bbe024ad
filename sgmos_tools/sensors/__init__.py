"""LiDAR sensors: the range-image model (model), built-in presets and published beam tables (presets, published,
beam_table), user sensor files (files, ouster), and the sensor a log declares or suggests (declared, guess)."""

from __future__ import annotations

from .files import load_sensor_file
from .model import KITTI_MEANS, KITTI_STDS, PROJECTIONS, Sensor
from .presets import PRESETS, get_sensor, sensor_vendor

__all__ = [
    "KITTI_MEANS",
    "KITTI_STDS",
    "PRESETS",
    "PROJECTIONS",
    "Sensor",
    "get_sensor",
    "load_sensor_file",
    "sensor_vendor",
]
