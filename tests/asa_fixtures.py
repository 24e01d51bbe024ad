"""A tiny ray-cast world for ASA tests: ground, two walls, a far wall and a car that can move."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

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


def kitti_images(kitti_seq: Path, sensor: Sensor) -> tuple[list[np.ndarray], np.ndarray]:
    """Range images of the real KITTI frames 0-2 in ``sensor`` and their ground-truth poses (LiDAR frame)."""
    from sgmos_tools import project
    from sgmos_tools.io.kitti import calib_tr, camera_to_lidar, read_bin, read_calib, read_poses

    tr = calib_tr(read_calib(kitti_seq / "calib.txt"))
    poses = camera_to_lidar(read_poses(kitti_seq / "poses.txt"), tr)
    images = [project(read_bin(kitti_seq / "velodyne" / f"{i:06d}.bin"), sensor).image for i in range(3)]
    return images, poses


def reference_targets(xyz: np.ndarray, valid: np.ndarray, T: np.ndarray, sensor: Sensor) -> np.ndarray:
    """Slow obvious ASA targets: nearest range wins, exact ties to the lowest source pixel."""
    from projection_reference import reference_rows_cols

    p = xyz.reshape(3, -1).astype(np.float64)
    x, y, z = (T[i, 0] * p[0] + T[i, 1] * p[1] + T[i, 2] * p[2] + T[i, 3] for i in range(3))
    r, row, col, ok = reference_rows_cols(x, y, z, sensor)  # method.md's formula, written apart from the code
    ok &= valid.reshape(-1)
    target = (row * sensor.W + col).astype(np.int64)
    out = np.full(p.shape[1], -1, dtype=np.int64)
    taken: set[int] = set()
    for s in np.lexsort((np.arange(p.shape[1]), r, target)):
        if ok[s] and target[s] not in taken:
            taken.add(int(target[s]))
            out[s] = target[s]
    return out


def batch_inputs(images: list[np.ndarray], Ts: list[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(xyz, valid, T) tensors of ASA for a batch of previous range images and their transforms."""
    img = torch.from_numpy(np.stack(images))
    return img[:, 1:4], img[:, 0] > 0, torch.from_numpy(np.stack(Ts))
