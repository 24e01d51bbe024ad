"""Tiny synthetic sequences for the training / segment / evaluate tests (no dependency on the simulator).

A street of axis-aligned boxes (road, two building rows, a parked car) and one car driving towards the sensor,
ray-cast for a 16 x 128 sensor with twice as many azimuths as columns (so pixels have losing points too).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from sgmos_tools.projection import project
from sgmos_tools.sensors import Sensor
from sgmos_tools.store import ScanRecord, SequenceStore, StoreWriter

TINY = Sensor("tiny16", 16, 128, 10.0, -20.0, 0.0, 60.0)

# (min xyz, max xyz, raw label)
STATIC_BOXES = [
    ((-60.0, -8.0, -2.2), (60.0, 8.0, -1.7), 40),  # road
    ((-60.0, 8.0, -1.7), (60.0, 12.0, 6.0), 50),  # buildings left
    ((-60.0, -12.0, -1.7), (60.0, -8.0, 6.0), 50),  # buildings right
    ((6.0, -6.5, -1.7), (10.0, -4.5, -0.2), 10),  # parked car
]


def _ray_boxes(dirs: np.ndarray, origin: np.ndarray, boxes: list) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit distance and label per ray (inf / 0 when nothing is hit)."""
    best = np.full(dirs.shape[0], np.inf)
    lab = np.zeros(dirs.shape[0], dtype=np.uint32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        for lo, hi, label in boxes:
            t1 = (np.asarray(lo) - origin) * inv
            t2 = (np.asarray(hi) - origin) * inv
            tmin = np.nanmax(np.minimum(t1, t2), axis=1)
            tmax = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (tmax >= np.maximum(tmin, 0.0)) & (tmin > 0.05)
            closer = hit & (tmin < best)
            best[closer] = tmin[closer]
            lab[closer] = label
    return best, lab


def render(i: int, seed: int, sensor: Sensor = TINY) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scan i of a sequence: (N, 4) points in the sensor frame, (N,) raw labels, 4x4 world pose."""
    rng = np.random.default_rng([seed, i])
    base = np.random.default_rng(seed)
    speed = base.uniform(0.8, 1.2)
    car_speed = base.uniform(1.0, 1.6)
    car_y = base.uniform(-3.0, 3.0)
    pos = np.array([speed * i, 0.0, 0.0])
    car_x = 18.0 - car_speed * i
    van_x = -14.0 + 1.5 * car_speed * i
    boxes = [
        *STATIC_BOXES,
        ((car_x, car_y - 1.25, -1.7), (car_x + 6.0, car_y + 1.25, 1.3), 252),
        ((van_x, 4.0, -1.7), (van_x + 5.0, 6.5, 1.0), 252),
    ]
    n_az = 2 * sensor.W
    az = np.linspace(np.pi, -np.pi, n_az, endpoint=False) - np.pi / n_az
    el = np.radians(np.linspace(sensor.fov_up, sensor.fov_down, sensor.H, endpoint=False)) - np.radians(
        sensor.fov / sensor.H / 2
    )
    A, E = np.meshgrid(az, el)
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
    dirs += rng.normal(0, 0.001, dirs.shape)
    origin = pos + np.array([0.0, 0.0, 0.0])
    dist, lab = _ray_boxes(dirs, origin, boxes)
    ok = np.isfinite(dist) & (dist < sensor.max_range)
    xyz = dirs[ok] * (dist[ok] + rng.normal(0, 0.01, ok.sum()))[:, None]
    inten = np.where(lab[ok] == 252, 0.6, 0.3) + rng.normal(0, 0.02, ok.sum())
    pts = np.concatenate([xyz, inten[:, None]], axis=1).astype(np.float32)
    pose = np.eye(4)
    pose[:3, 3] = pos
    return pts, lab[ok], pose


def scan_permutation(i: int, n: int, permute: int) -> np.ndarray:
    """The order make_store(permute=...) gives scan i's n points: out[j] = original[perm[j]]."""
    return np.random.default_rng([permute, i]).permutation(n)


def make_store(
    root: Path, frames: int = 8, seed: int = 0, sensor: Sensor = TINY, permute: int | None = None
) -> SequenceStore:
    """A finished store of ``frames`` synthetic scans with ground-truth labels and exact poses; with ``permute``
    every scan's points (and labels) are shuffled by :func:`scan_permutation`."""
    writer = StoreWriter(root, sensor=sensor, params={"source": f"synthetic seed {seed}", "frames": frames})
    records, poses = [], []
    for i in range(frames):
        pts, lab, pose = render(i, seed, sensor)
        if permute is not None:
            perm = scan_permutation(i, pts.shape[0], permute)
            pts, lab = pts[perm], lab[perm]
        proj = project(pts, sensor)
        name = f"{i:06d}"
        writer.write_scan(name, points=pts, image=proj.image, index=proj.index, row=proj.row, col=proj.col, labels=lab)
        records.append(ScanRecord(name, pts.shape[0]))
        poses.append(pose)
    return writer.finalize(
        records,
        poses=np.stack(poses),
        times=np.arange(frames) * 0.1,
        poses_source="dataset",
        has_labels=True,
        has_point_times=False,
    )


@pytest.fixture(autouse=True, scope="module")
def torch_one_thread() -> Iterator[None]:
    """One torch thread per test module (set up before the module's own fixtures): on a shared 2-core machine,
    two OpenMP threads that wait for each other spin through scheduler slices and make tiny networks 10 to 20
    times slower."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
