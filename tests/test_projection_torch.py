"""The torch backend of the one projection formula gives the numba projection's pixels.

Both backends evaluate the same float64 formula; they could differ only where a libm and torch's atan2/asin
disagree by an ulp right at a pixel boundary (a point within ~1e-13 of a boundary). No such point occurs in these
clouds, so the comparison is exact; a single disagreeing point would show as a failure here, not be tolerated.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)

from sgmos_tools import get_sensor, project
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.projection.spherical import torch_pixel
from sgmos_tools.sensors import Sensor


def torch_rows_cols(points: np.ndarray, sensor: Sensor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = torch.from_numpy(np.asarray(points, dtype=np.float32)[:, :3].astype(np.float64))
    r, row, col, valid = torch_pixel()(
        p[:, 0],
        p[:, 1],
        p[:, 2],
        sensor.fov_up_rad,
        sensor.fov_down_rad,
        sensor.H,
        sensor.W,
        float(sensor.min_range),
        float(sensor.max_range),
    )
    row = torch.where(valid, row, -1.0).to(torch.int32).numpy()
    col = torch.where(valid, col, -1.0).to(torch.int32).numpy()
    return row, col, r.numpy()


@pytest.mark.parametrize("frame", range(6))
@pytest.mark.parametrize("name", ["hdl64", "hdl64-512", "vlp16"])
def test_real_scans_same_pixels(kitti_seq, frame, name):
    sensor = get_sensor(name)
    pts = read_bin(kitti_seq / "velodyne" / f"{frame:06d}.bin")
    proj = project(pts, sensor)
    row, col, r = torch_rows_cols(pts, sensor)
    np.testing.assert_array_equal(row, proj.row)
    np.testing.assert_array_equal(col, proj.col)
    # the winners' ranges agree too (the image stores them as float32)
    hit = proj.index >= 0
    np.testing.assert_array_equal(r[proj.index[hit]].astype(np.float32), proj.image[0][hit])


@pytest.mark.parametrize("seed", range(4))
def test_random_clouds_same_pixels(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(scale=30.0, size=(50000, 4)).astype(np.float32)
    pts[:10] = [np.nan, 0, 0, 0]
    pts[10:20] = [np.inf, 1, 1, 0]
    pts[20:30] = 0.0
    pts[30:40] = [0, 0, 1e-30, 0]
    sensor = Sensor("t", 32, 256, 15.0, -25.0, 0.5, 80.0)
    proj = project(pts, sensor)
    row, col, _ = torch_rows_cols(pts, sensor)
    np.testing.assert_array_equal(row, proj.row)
    np.testing.assert_array_equal(col, proj.col)
    assert (row[:30] == -1).all()
    assert (row >= 0).sum() > 40000


def test_torch_backend_on_columns_edges():
    """Points exactly behind (yaw = +-pi) and on the horizon land on the clamped edge columns like numba."""
    sensor = get_sensor("hdl64-512")
    pts = np.array([[-10, 0, 0, 0], [-10, -0.0, 0, 0], [-10, -1e-9, 0, 0], [0, -10, 0, 0], [10, 0, 0, 0]], np.float32)
    row, col, _ = torch_rows_cols(pts, sensor)
    proj = project(pts, sensor)
    np.testing.assert_array_equal(col, proj.col)
    np.testing.assert_array_equal(row, proj.row)
