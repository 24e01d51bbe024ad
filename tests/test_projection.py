"""The numba projection equals an independent reference of method.md's formula exactly, on real scans and random
clouds, edge cases included."""

from __future__ import annotations

import math

import numpy as np
import pytest
from projection_reference import reference_pixel_math, reference_pixels, reference_project

from sgmos_tools import get_sensor, project
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.sensors import Sensor


def assert_same(points: np.ndarray, sensor: Sensor) -> None:
    p = project(points, sensor)
    image, index, row, col = reference_project(points, sensor)
    np.testing.assert_array_equal(p.row, row)
    np.testing.assert_array_equal(p.col, col)
    np.testing.assert_array_equal(p.index, index)
    np.testing.assert_array_equal(p.image, image)


@pytest.mark.parametrize("frame", range(6))
def test_real_scans_match_reference(kitti_seq, frame):
    pts = read_bin(kitti_seq / "velodyne" / f"{frame:06d}.bin")
    assert_same(pts, get_sensor("hdl64"))


@pytest.mark.parametrize("name", ["hdl64-512", "vlp16", "os1-128"])
def test_real_scan_other_sensors(kitti_seq, name):
    assert_same(read_bin(kitti_seq / "velodyne" / "000000.bin"), get_sensor(name))


@pytest.mark.parametrize("seed", range(5))
def test_random_clouds_match_reference(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(scale=20.0, size=(20000, 4)).astype(np.float32)
    # many duplicates and ties: the tie rule must agree too
    pts[:500] = pts[500:1000]
    assert_same(pts, Sensor("tiny", 16, 64, 10.0, -30.0))


@pytest.mark.parametrize("name", ["hdl64", "os1-128"])
def test_numpy_reference_equals_the_per_point_math_formula(kitti_seq, name):
    """The reference itself, checked once more point by point with math.atan2 / math.asin (a sample of a real scan)."""
    sensor = get_sensor(name)
    pts = read_bin(kitti_seq / "velodyne" / "000003.bin")[::25]
    _, row, col, _ = reference_pixels(pts, sensor)
    want = np.array([reference_pixel_math(float(x), float(y), float(z), sensor) for x, y, z in pts[:, :3]])
    assert len(want) == len(pts) > 4000
    np.testing.assert_array_equal(row, want[:, 0])
    np.testing.assert_array_equal(col, want[:, 1])
    p = project(pts, sensor)
    np.testing.assert_array_equal(p.row, want[:, 0])
    np.testing.assert_array_equal(p.col, want[:, 1])


def test_formula_known_pixels():
    s = Sensor("t", 64, 2048, 3.0, -25.0)
    pts = np.array(
        [[10, 0, 0, 0.5], [0, 10, 0, 0.1], [-10, 1e-6, 0, 0], [10, 0, 10 * math.tan(math.radians(3.0 - 1e-6)), 0]],
        dtype=np.float32,
    )
    p = project(pts, s)
    # straight ahead: yaw 0 -> u = W/2; pitch 0 -> v = (1 - 25/28) * 64 = 6.857
    assert (p.row[0], p.col[0]) == (6, 1024)
    # +y is yaw +90 deg -> u = W/4
    assert p.col[1] == 512
    # behind: yaw ~ +pi -> u ~ 0
    assert p.col[2] == 0
    # at the top of the field of view -> row 0
    assert p.row[3] == 0
    assert p.image[0, 6, 1024] == pytest.approx(10.0)
    assert p.image[4, 6, 1024] == pytest.approx(0.5)


def test_closest_point_wins_and_all_points_keep_pixels():
    s = Sensor("t", 16, 64, 10.0, -30.0)
    pts = np.array([[20, 0, 0, 1], [10, 0, 0, 2], [30, 0, 0, 3]], dtype=np.float32)
    p = project(pts, s)
    assert len({(r, c) for r, c in zip(p.row, p.col, strict=True)}) == 1
    assert p.index[p.row[0], p.col[0]] == 1
    assert p.image[4, p.row[0], p.col[0]] == 2
    assert (p.index >= 0).sum() == 1


def test_invalid_points_never_win_or_crash():
    s = get_sensor("hdl64-512")
    pts = np.array(
        [[np.nan, 1, 1, 0], [np.inf, 0, 0, 0], [0, 0, 0, 0], [1, -np.inf, 0, 0], [5, 0, -1, 0.3]], dtype=np.float32
    )
    p = project(pts, s)
    np.testing.assert_array_equal(p.row[:4], -1)
    np.testing.assert_array_equal(p.col[:4], -1)
    assert p.row[4] >= 0
    assert set(np.unique(p.index)) == {-1, 4}
    assert np.isfinite(p.image).all()


def test_empty_pixels_convention():
    s = Sensor("t", 16, 64, 10.0, -30.0)
    p = project(np.array([[10, 0, 0, 1]], dtype=np.float32), s)
    empty = p.index < 0
    assert (p.image[0][empty] == -1).all()
    assert (p.image[1:, empty] == 0).all()
    assert p.image.dtype == np.float32 and p.index.dtype == np.int32
    assert p.row.dtype == np.int32 and p.col.dtype == np.int32


def test_empty_scan_and_bad_shape():
    s = Sensor("t", 16, 64, 10.0, -30.0)
    p = project(np.zeros((0, 4), dtype=np.float32), s)
    assert (p.index == -1).all() and p.row.shape == (0,)
    from sgmos_tools.errors import InputError

    with pytest.raises(InputError):
        project(np.zeros((5, 3), dtype=np.float32), s)


def test_range_limits_exclude_points():
    s = Sensor("t", 16, 64, 10.0, -30.0, min_range=2.0, max_range=50.0)
    p = project(np.array([[1, 0, 0, 0], [60, 0, 0, 0], [10, 0, 0, 0]], dtype=np.float32), s)
    assert list(p.row[:2]) == [-1, -1] and p.row[2] >= 0
    # the limits themselves (ranges exactly 2 and 50): the valid ranges are (min_range, max_range]
    edge = project(np.array([[2, 0, 0, 0], [0, 50, 0, 0], [0, 0, -2.5, 0]], dtype=np.float32), s)
    assert edge.row[0] == -1 and edge.row[1] >= 0 and edge.row[2] == 15
