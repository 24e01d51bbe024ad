"""A tiny ray-cast world for ASA tests: ground, two walls, a far wall and a car that can move."""

from __future__ import annotations

import math

import numpy as np

from sgmos_tools.sensors import Sensor

GROUND, WALL, CAR = 1, 2, 3
SENSOR_HEIGHT = 1.7


def pose(x: float, y: float, yaw_deg: float) -> np.ndarray:
    """World <- sensor transform: position (x, y, 0) and a yaw."""
    a = math.radians(yaw_deg)
    T = np.eye(4)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    T[:2, 3] = [x, y]
    return T


def _boxes(car_x: float | None) -> list[tuple[np.ndarray, np.ndarray, int]]:
    h = -SENSOR_HEIGHT
    boxes = [
        (np.array([-40.0, 8.0, h]), np.array([40.0, 9.0, 3.0]), WALL),
        (np.array([-40.0, -9.0, h]), np.array([40.0, -8.0, 3.0]), WALL),
        (np.array([30.0, -9.0, h]), np.array([31.0, 9.0, 3.0]), WALL),
    ]
    if car_x is not None:
        boxes.append((np.array([car_x, -4.0, h]), np.array([car_x + 4.0, -2.2, h + 1.5]), CAR))
    return boxes


def ray_cast(sensor: Sensor, T_world_sensor: np.ndarray, car_x: float | None) -> tuple[np.ndarray, np.ndarray]:
    """One ray per pixel centre (car_x None: no car) -> (N, 4) float32 points in the sensor frame, (N,) classes."""
    H, W = sensor.H, sensor.W
    v, u = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    yaw = (1.0 - 2.0 * u / W) * math.pi
    pitch = sensor.fov_down_rad + (1.0 - v / H) * sensor.fov_rad
    d = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], -1).reshape(-1, 3)
    R, o = T_world_sensor[:3, :3], T_world_sensor[:3, 3]
    dw = d @ R.T
    best = np.full(d.shape[0], np.inf)
    cls = np.zeros(d.shape[0], dtype=np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tg = (-SENSOR_HEIGHT - o[2]) / dw[:, 2]
        hit = (dw[:, 2] < 0) & (tg < best)
        best[hit], cls[hit] = tg[hit], GROUND
        for lo, hi, c in _boxes(car_x):
            t1, t2 = (lo - o) / dw, (hi - o) / dw
            tnear = np.nanmax(np.minimum(t1, t2), axis=1)
            tfar = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (tnear <= tfar) & (tnear > 0) & (tnear < best)
            best[hit], cls[hit] = tnear[hit], c
    keep = np.isfinite(best) & (best < sensor.max_range)
    pts = (d[keep] * best[keep, None]).astype(np.float32)
    return np.concatenate([pts, np.zeros((pts.shape[0], 1), np.float32)], 1), cls[keep]
