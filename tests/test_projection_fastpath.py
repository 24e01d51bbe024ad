"""The SIMD fast path of the numba projection is spherical.py's formula: angles within 2 ulp of libm, continuous
(v, u) within 1e-12 pixels of the numpy formula (far inside the 1e-9 guard), and points near a pixel edge are
recomputed with libm, so project() gives the reference's pixels."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from projection_reference import reference_project, reference_uv

from sgmos_tools import get_sensor, project
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.projection import numba_kernel
from sgmos_tools.projection.numba_fast import GUARD, asin_fast, atan2_fast, fast_uv
from sgmos_tools.sensors import Sensor


@numba.njit
def _atan2_all(y, x, out):
    for i in range(y.shape[0]):
        out[i] = atan2_fast(y[i], x[i])


@numba.njit
def _asin_all(s, out):
    for i in range(s.shape[0]):
        out[i] = asin_fast(s[i])


@numba.njit
def _uv_all(pts, fov_up, fov_down, H, W, out):
    for i in range(pts.shape[0]):
        _, v, u, valid = fast_uv(pts[i, 0], pts[i, 1], pts[i, 2], fov_up, fov_down, H, W, 0.0, np.inf)
        out[i, 0] = v
        out[i, 1] = u
        out[i, 2] = valid


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b) / np.spacing(np.maximum(np.abs(b), np.finfo(np.float64).tiny))


def test_atan2_fast_within_one_ulp_of_libm_signed_zeros_included():
    rng = np.random.default_rng(0)
    n = 200_000
    y = rng.normal(size=n) * np.exp(rng.uniform(-30, 30, n))
    x = rng.normal(size=n) * np.exp(rng.uniform(-30, 30, n))
    # the reduction boundaries of the polynomial (|y/x| = 7/16, 11/16, 1 and their inverses), both signs
    k = 4000
    x[:k] = y[:k] * rng.choice([1, -1, 7 / 16, -11 / 16, 16 / 7, -16 / 11, 1 + 1e-15], k)
    specials = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1.0, 0.0), (-1.0, -0.0), (0.0, -5.0)]
    y[k : k + len(specials)], x[k : k + len(specials)] = np.array(specials).T
    out = np.empty(n)
    _atan2_all(y, x, out)
    ref = np.array([math.atan2(b, a) for b, a in zip(y, x, strict=True)])
    assert ulps(out, ref).max() <= 1.0
    assert (np.signbit(out) == np.signbit(ref)).all()


def test_asin_fast_within_two_ulp_of_libm():
    rng = np.random.default_rng(1)
    s = np.concatenate([rng.uniform(-1, 1, 200_000), [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1e-300, 0.975, 0.4999999]])
    out = np.empty(len(s))
    _asin_all(s, out)
    ref = np.array([math.asin(v) for v in s])
    assert ulps(out, ref).max() <= 2.0
    assert (np.signbit(out) == np.signbit(ref)).all()


def numpy_uv(pts: np.ndarray, s: Sensor) -> tuple[np.ndarray, np.ndarray]:
    """The continuous (v, u) of method.md's formula, from the independent reference (no floor, no clamp)."""
    _, v, u = reference_uv(pts[:, 0], pts[:, 1], pts[:, 2], s)
    return v, u


@pytest.mark.parametrize("name", ["hdl64", "os1-128"])
def test_fast_uv_is_the_numpy_formula(name):
    s = get_sensor(name)
    rng = np.random.default_rng(2)
    d = rng.normal(size=(300_000, 3))
    d *= np.exp(rng.uniform(-5, 5, (len(d), 1)))
    d[:1000, 2] = 0.0  # in the horizontal plane
    d[1000:2000, :2] = 0.0  # straight up or down
    d = d.astype(np.float32).astype(np.float64)  # scans are float32
    out = np.empty((len(d), 3))
    _uv_all(d, s.fov_up_rad, s.fov_down_rad, s.H, s.W, out)
    v, u = numpy_uv(d, s)
    assert out[:, 2].all()
    # 1e-12 pixels: a thousand times inside the guard, so a point the guard lets through floors like numpy's
    assert np.abs(out[:, 0] - v).max() < 1e-3 * GUARD
    assert np.abs(out[:, 1] - u).max() < 1e-3 * GUARD


def edge_cloud() -> np.ndarray:
    """Points on axes and diagonals at heights that put v or u on (or a hair from) a pixel edge."""
    rng = np.random.default_rng(3)
    yaw = np.concatenate([np.arange(8) * np.pi / 4, rng.uniform(-np.pi, np.pi, 200)])
    pts = []
    for a in yaw:
        for z in (0.0, -0.0, 1.0, -1.0, 0.3):
            for r in (1.0, 7.0, 50.0):
                pts.append([r * math.cos(a), r * math.sin(a), z, 0.5])
    pts += [[-5.0, 0.0, 0.0, 1], [-5.0, -0.0, 0.0, 1], [0.0, 0.0, 3.0, 1], [-0.0, -0.0, -3.0, 1]]
    return np.array(pts, dtype=np.float32)


@pytest.mark.parametrize("sensor", [Sensor("t", 16, 64, 10.0, -30.0), get_sensor("hdl64")])
def test_points_on_pixel_edges_take_the_libm_path_and_match_reference(sensor):
    pts = edge_cloud()
    n = len(pts)
    rng = np.empty(n)
    row = np.empty(n, np.int32)
    col = np.empty(n, np.int32)
    args = (pts, sensor.fov_up_rad, sensor.fov_down_rad, sensor.H, sensor.W, 0.0, math.inf)
    near = numba_kernel._pixels_fast(*args, rng, row, col)
    assert near == (row == -2).sum() > 50  # the guard fires, and the count is right
    image, index, ref_row, ref_col = reference_project(pts, sensor)
    p = project(pts, sensor)
    for a, b in zip((p.image, p.index, p.row, p.col), (image, index, ref_row, ref_col), strict=True):
        np.testing.assert_array_equal(a, b)


def project_with(pts: np.ndarray, s: Sensor, fast: bool) -> tuple[np.ndarray, ...]:
    image = np.zeros((5, s.H, s.W), np.float32)
    image[0] = -1.0
    index = np.full((s.H, s.W), -1, np.int32)
    row, col = np.empty(len(pts), np.int32), np.empty(len(pts), np.int32)
    lim = (s.fov_up_rad, s.fov_down_rad, s.H, s.W, float(s.min_range), float(s.max_range))
    numba_kernel.project_kernel(pts, *lim, image, index, row, col, fast=fast)
    return image, index, row, col


def test_fast_and_libm_paths_agree_on_real_scans(kitti_seq):
    s = get_sensor("hdl64")
    for frame in (0, 3):
        pts = read_bin(kitti_seq / "velodyne" / f"{frame:06d}.bin")
        for a, b in zip(project_with(pts, s, True), project_with(pts, s, False), strict=True):
            np.testing.assert_array_equal(a, b)


def test_invalid_points_on_the_fast_path():
    s = Sensor("t", 16, 64, 10.0, -30.0, min_range=1.0, max_range=40.0)
    pts = np.array(
        [[np.nan, 1, 1, 0], [np.inf, 0, 0, 0], [0, 0, 0, 0], [0.5, 0, 0, 0], [50, 0, 0, 0], [5, 1, -1, 0.3]],
        dtype=np.float32,
    )
    image, index, row, col = project_with(pts, s, True)
    assert np.isfinite(image).all()
    assert list(row[:5]) == [-1] * 5 and list(col[:5]) == [-1] * 5
    assert row[5] >= 0 and set(np.unique(index)) == {-1, 5}
