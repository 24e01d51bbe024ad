"""The beam-aware projection: backends agree, an independent forward model, and the real Ouster frames."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sgmos_tools import get_sensor
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.projection import project
from sgmos_tools.projection.modes import pixel_function

OUSTER_JSON = "OS-1-128_v2.3.0_1024x10.json"


def fire(sensor, rows: np.ndarray, cols: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Independent forward model (Ouster's XYZLut in the sensor frame): points of firings (row, column).

    Firing column m is cast at yaw pi (1 - 2 m / W) from a beam origin ``n`` off the axis, the beam tilted by its
    elevation and turned by its azimuth offset; the lidar origin sits ``lidar_z`` above the sensor origin.
    """
    t = sensor.beams
    W = sensor.W
    psi = np.pi * (1.0 - 2.0 * cols / W)
    el = np.radians(np.asarray(t.elevation))[rows]
    az = np.radians(np.asarray(t.azimuth or [0.0] * t.beams))[rows]
    n = t.beam_origin_m
    d = ranges - n
    x = n * np.cos(psi) + d * np.cos(el) * np.cos(psi + az)
    y = n * np.sin(psi) + d * np.cos(el) * np.sin(psi + az)
    z = d * np.sin(el) + t.lidar_z_m
    return np.stack([x, y, z, np.full_like(x, 0.5)], axis=1).astype(np.float32)


@pytest.mark.parametrize("name", ["os0-128-beams", "vlp32c-beams", "pandar40p-beams", "hdl64e-beams", "vls128-beams"])
def test_fired_points_land_on_their_destaggered_pixel(name):
    s = get_sensor(name)
    rng = np.random.default_rng(3)
    rows = rng.integers(0, s.H, 20000)
    cols = rng.integers(0, s.W, 20000)
    pts = fire(s, rows, cols, rng.uniform(1.0, 0.9 * s.max_range, rows.size))
    proj = project(pts, s)
    shift = np.asarray(s.beams.pixel_shift or [0] * s.H)
    assert np.array_equal(proj.row, rows)
    assert np.array_equal(proj.col, (cols + shift[rows]) % s.W)


def test_ring_field_picks_the_row():
    s = get_sensor("vlp16-beams")
    rng = np.random.default_rng(4)
    rows = rng.integers(0, 16, 5000)
    cols = rng.integers(0, s.W, 5000)
    pts = fire(s, rows, cols, rng.uniform(2.0, 50.0, 5000))
    ring = np.asarray(s.beams.ring_to_row).argsort()[rows]  # the driver's laser id of each row
    pts[:, 2] += 0.5  # points moved off their beam: only the ring can still give the row
    proj = project(pts, s, ring=ring)
    assert np.array_equal(proj.row, rows)
    bad = ring.astype(np.float64)
    bad[:10] = [np.nan, -1, 16, 99, np.inf, -np.inf, 1e9, -5, 15.0, 0.0]  # garbage rings fall back, never abort
    project(pts, s, ring=bad)


@pytest.mark.parametrize("name", ["os1-128-beams", "vlp32c-beams", "hdl64e-beams"])
def test_numba_numpy_torch_agree(name, kitti_seq):
    s = get_sensor(name)
    pts = read_bin(kitti_seq / "velodyne" / "000000.bin")
    rng = np.random.default_rng(5)
    extra = rng.normal(0, 30, (2000, 4)).astype(np.float32)
    extra[:5, :3] = [[np.nan, 0, 0], [np.inf, 1, 1], [0, 0, 0], [1e9, 0, 0], [0, 0, 1e-3]]
    pts = np.concatenate([pts, extra])
    proj = project(pts, s)
    x, y, z = (pts[:, k].astype(np.float64) for k in range(3))
    r, row, col, ok = pixel_function(s)(x, y, z)
    tr, trow, tcol, tok = pixel_function(s, "torch")(*(torch.from_numpy(v) for v in (x, y, z)))
    assert np.array_equal(np.where(ok, row, -1).astype(np.int32), proj.row)
    assert np.array_equal(np.where(ok, col, -1).astype(np.int32), proj.col)
    assert np.array_equal(tok.numpy(), ok)
    assert np.array_equal(trow.numpy()[ok], row[ok]) and np.array_equal(tcol.numpy()[ok], col[ok])
    assert np.allclose(tr.numpy()[ok], r[ok], rtol=1e-12, atol=0)  # sqrt may differ in the last ulp


def test_real_ouster_preprocess_destaggered_every_return_keeps_its_pixel(ouster_root, tmp_path):
    """Reference: the SDK's staggered pixel of each point (pixels/*.npy) shifted by pixel_shift_by_row."""
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.store import SequenceStore

    meta = json.loads((ouster_root / OUSTER_JSON).read_text())
    shift = np.asarray(meta["data_format"]["pixel_shift_by_row"])
    W = meta["data_format"]["columns_per_frame"]
    seq = ouster_root / "sequences" / "00"
    (res,) = preprocess_input(seq, tmp_path / "store", sensor=str(ouster_root / OUSTER_JSON), workers=1)
    store = SequenceStore(res.store.root)
    assert store.manifest["sensor"]["projection"] == "beams"
    for i in range(len(store)):
        staggered = np.load(seq / "pixels" / f"{i:06d}.npy")
        row, col = (a.astype(np.int64) for a in store.pixels(i))
        assert np.array_equal(row, staggered[:, 0])
        assert np.array_equal(col, (staggered[:, 1] + shift[staggered[:, 0]]) % W)
        index = store.index_map(i)
        assert np.array_equal(index[row, col], np.arange(row.size))  # every return wins its own pixel
        image = store.range_image(i)
        assert np.allclose(image[1:4, row, col].T, store.points(i)[:, :3])
