"""Small synthetic stores for the map tests: a ground plane, a wall, a parked car and a car driving past,
seen by a sensor moving along x, with SemanticKITTI ground truth (40 road, 50 building, 10 car, 252 moving car)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sgmos_tools.geometry import invert, transform_points
from sgmos_tools.labels import MOS_MOVING, MOS_STATIC, to_mos
from sgmos_tools.projection import project
from sgmos_tools.sensors import get_sensor
from sgmos_tools.store import ScanRecord, SequenceStore, StoreWriter
from sgmos_tools.store.predictions import prepare_predictions_dir, write_prediction

ROAD, BUILDING, CAR, MOVING_CAR = 40, 50, 10, 252


def pose_at(t: int) -> np.ndarray:
    """World <- sensor: forward 0.5 m per scan with a slow yaw, sensor 1.7 m above the ground."""
    yaw = 0.01 * t
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:3, 3] = [0.5 * t, 0.02 * t, 1.7]
    return T


def _box(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """Points on the surface of an axis-aligned box."""
    p = rng.uniform(lo, hi, size=(n, 3))
    axis = rng.integers(0, 3, n)
    side = rng.integers(0, 2, n)
    p[np.arange(n), axis] = np.where(side == 1, hi[axis], lo[axis])
    return p


def world_scan(t: int, n_static: int = 3000, n_moving: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """World-frame points (N, 4 with intensity) and raw labels seen at scan ``t`` (a fresh sample every scan)."""
    rng = np.random.default_rng(1000 + t)
    cx = 0.5 * t
    g = rng.uniform([cx - 20, -10, 0], [cx + 20, 10, 0], size=(n_static // 2, 3))
    wall = np.column_stack(
        [rng.uniform(cx - 20, cx + 20, n_static // 3), np.full(n_static // 3, 9.0), rng.uniform(0, 4, n_static // 3)]
    )
    n_park = n_static - g.shape[0] - wall.shape[0]
    parked = _box(rng, np.array([6.0, 4.0, 0.3]), np.array([10.0, 6.0, 1.5]), n_park)
    car_x = 2.0 + 1.2 * t  # faster than the sensor: it drives past
    moving = _box(rng, np.array([car_x, -4.0, 0.3]), np.array([car_x + 4.0, -2.0, 1.5]), n_moving)
    xyz = np.concatenate([g, wall, parked, moving])
    labels = np.concatenate(
        [
            np.full(g.shape[0], ROAD),
            np.full(wall.shape[0], BUILDING),
            np.full(n_park, CAR),
            np.full(n_moving, MOVING_CAR),
        ]
    ).astype(np.uint32)
    inten = rng.uniform(0, 1, xyz.shape[0])
    return np.column_stack([xyz, inten]), labels


def make_store(root: Path, n_scans: int = 12, *, sensor: str = "vlp16", **scene: int) -> SequenceStore:
    """A finished store of ``n_scans`` synthetic scans with ground-truth labels."""
    sens = get_sensor(sensor)
    writer = StoreWriter(root, sensor=sens, params={"source": "map-test-synthetic", "n": n_scans, **scene})
    poses, records = [], []
    for t in range(n_scans):
        world, labels = world_scan(t, **scene)
        T = pose_at(t)
        local = transform_points(invert(T), world[:, :3])
        pts = np.column_stack([local, world[:, 3]]).astype(np.float32)
        proj = project(pts, sens)
        name = f"{t:06d}"
        writer.write_scan(
            name, points=pts, image=proj.image, index=proj.index, row=proj.row, col=proj.col, labels=labels
        )
        poses.append(T)
        records.append(ScanRecord(name, pts.shape[0]))
    return writer.finalize(
        records,
        poses=np.stack(poses),
        times=np.arange(n_scans) * 0.1,
        poses_source="dataset",
        has_labels=True,
        has_point_times=False,
    )


def write_noisy_predictions(
    store: SequenceStore, out: Path, *, miss: float = 0.1, false_alarm: float = 0.01, seed: int = 0
) -> Path:
    """Predictions from the ground truth with a share of moving points missed and static points flagged."""
    rng = np.random.default_rng(seed)
    prepare_predictions_dir(out, {"method": "noisy-ground-truth", "miss": miss, "false_alarm": false_alarm})
    for i, name in enumerate(store.names):
        mos = to_mos(store.labels(i))
        flip_m = (mos == MOS_MOVING) & (rng.random(mos.size) < miss)
        flip_s = (mos == MOS_STATIC) & (rng.random(mos.size) < false_alarm)
        pred = mos.copy()
        pred[flip_m] = MOS_STATIC
        pred[flip_s] = MOS_MOVING
        write_prediction(out, name, pred)
    return out


def make_sim_store(root: Path, frames: int = 20, *, sensor: str = "hdl64-512", seed: int = 0) -> SequenceStore:
    """A store of ``frames`` scans rendered by the SIM helper's simulator (ray-cast town, exact ground truth)."""
    from sgmos_tools.sim import Simulator, build_scene

    sim = Simulator(build_scene(seed), sensor)
    writer = StoreWriter(root, sensor=sim.sensor, params={"source": "map-test-sim", "frames": frames, "seed": seed})
    poses, records = [], []
    for i in range(frames):
        pts, labels, pose = sim.render(i)
        proj = project(pts, sim.sensor)
        name = f"{i:06d}"
        writer.write_scan(
            name, points=pts, image=proj.image, index=proj.index, row=proj.row, col=proj.col, labels=labels
        )
        poses.append(pose)
        records.append(ScanRecord(name, pts.shape[0]))
    return writer.finalize(
        records,
        poses=np.stack(poses),
        times=np.arange(frames) / sim.rate,
        poses_source="dataset",
        has_labels=True,
        has_point_times=False,
    )
