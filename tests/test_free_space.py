"""Free-space images (the ``free`` MOS input): the numpy and torch versions agree on real KITTI scans with their real
poses, both match a reference that walks the points one by one with the independent projection formula, and the
sign means what the definition says on a hand-made scene."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from network_fixtures import kitti_scan_pair, one_torch_thread  # noqa: F401 (autouse)
from projection_reference import reference_rows_cols

from sgmos_tools import get_sensor, project
from sgmos_tools.models.free_space import free_space_images
from sgmos_tools.projection.free_space import free_space_stack

SENSOR = get_sensor("hdl64-512")


def reference_free_space(cur: np.ndarray, prev: np.ndarray, T_k0: np.ndarray) -> np.ndarray:
    """Per pixel, with np.linalg.inv and the reference projection: scan k's range past the point, relative."""
    H, W = cur.shape[1:]
    Ti = np.linalg.inv(T_k0)
    out = np.zeros((H, W), dtype=np.float32)
    rows, cols = np.nonzero(cur[0] > 0)
    xyz = cur[1:4, rows, cols].T.astype(np.float64)
    moved = xyz @ Ti[:3, :3].T + Ti[:3, 3]
    r, row, col, ok = reference_rows_cols(moved[:, 0], moved[:, 1], moved[:, 2], SENSOR)
    for i in np.nonzero(ok)[0]:
        rk = float(prev[0, row[i], col[i]])
        if rk > 0:
            out[rows[i], cols[i]] = min(1.0, max(-1.0, (rk - r[i]) / r[i]))
    return out


@pytest.fixture(scope="module")
def kitti_scans(kitti_seq):
    _, ranges, rel = kitti_scan_pair(kitti_seq, SENSOR)
    return ranges, rel


def test_numpy_and_torch_free_space_agree_on_real_scans(kitti_scans) -> None:
    ranges, rel = kitti_scans
    cpu = free_space_stack(ranges, rel, 2, SENSOR)
    t = free_space_images(torch.from_numpy(ranges)[None], torch.from_numpy(rel)[None], 2, SENSOR)[0].numpy()
    assert cpu.shape == (2, SENSOR.H, SENSOR.W) and cpu.dtype == np.float32
    np.testing.assert_array_equal(t, cpu)


def test_free_space_matches_the_definition_on_real_scans(kitti_scans) -> None:
    ranges, rel = kitti_scans
    got = free_space_stack(ranges, rel, 2, SENSOR)
    valid = ranges[0, 0] > 0
    for k in range(2):
        want = reference_free_space(ranges[0], ranges[k + 1], rel[k])
        # an inverse by np.linalg.inv and a matmul round differently in the last bit: a few pixels may move
        assert np.isclose(got[k], want, rtol=1e-5, atol=1e-6).mean() > 0.999
        seen = np.count_nonzero(got[k][valid]) / np.count_nonzero(valid)
        assert seen > 0.8
    # with the real motion, most of the static street lines up (|value| small); with none, far fewer pixels do
    aligned = np.mean(np.abs(got[1][got[1] != 0]) < 0.05)
    still = free_space_stack(ranges[[0, 2]], np.eye(4)[None], 1, SENSOR)[0]
    assert aligned > 0.6 and aligned > np.mean(np.abs(still[still != 0]) < 0.05) + 0.1


def test_free_space_reads_moved_in_positive_and_hidden_negative() -> None:
    """A wall 20 m ahead seen by scan k; the current scan sees a box at 10 m in front of part of it: +1 there (scan
    k saw 10 m past it). Swapped, the wall points behind the box read -0.5 (scan k saw the box in front)."""
    az = np.radians(np.linspace(-20, 20, 400))
    el = np.radians(np.linspace(-20, 2, 60))
    A, E = np.meshgrid(az, el)
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    wall = d * (20.0 / d[:, :1])
    box = np.abs(np.degrees(np.arctan2(d[:, 1], d[:, 0]))) < 5
    cur = wall.copy()
    cur[box] = d[box] * (10.0 / d[box, :1])
    imgs = [project(np.concatenate([p, np.zeros((len(p), 1))], 1).astype(np.float32), SENSOR).image
            for p in (cur, wall)]  # fmt: skip
    fwd = free_space_stack(np.stack(imgs), np.eye(4)[None], 1, SENSOR)[0]
    back = free_space_stack(np.stack(imgs[::-1]), np.eye(4)[None], 1, SENSOR)[0]
    hit = imgs[0][0] > 0
    near = hit & (imgs[0][0] < 15)
    assert near.sum() > 20 and (hit & ~near).sum() > 20
    np.testing.assert_allclose(fwd[near], 1.0, atol=0.05)  # (20 - 10) / 10, within a pixel's spread of ranges
    np.testing.assert_allclose(fwd[hit & ~near], 0.0, atol=0.02)
    np.testing.assert_allclose(back[near], -0.5, atol=0.05)
    # a point outside scan k's view or over an empty pixel of it reads 0
    assert np.all(free_space_stack(np.stack([imgs[0], np.zeros_like(imgs[0]) - 1]), np.eye(4)[None], 1, SENSOR) == 0)


def test_free_space_follows_scan_k_rays_not_the_current_ones() -> None:
    """Scan k stood 2 m to the side: the pose moves the point into its frame before the lookup (a point 10 m ahead
    of the current sensor sits sqrt(10^2 + 2^2 + 1) from scan k, which saw 1.5 times as far along that ray)."""
    p = np.array([[10.0, 0.0, -1.0, 0.0]], dtype=np.float32)
    cur = project(p, SENSOR).image
    T_k0 = np.eye(4)
    T_k0[1, 3] = 2.0  # scan k's origin at y = 2 in the current frame
    behind = np.array([[15.0, -3.0, -1.5, 0.0]], dtype=np.float32)  # on scan k's ray through the point, 1.5x as far
    prev = project(behind, SENSOR).image
    r_k = math.sqrt(10.0**2 + 2.0**2 + 1.0)
    got = free_space_stack(np.stack([cur, prev]), T_k0[None], 1, SENSOR)[0]
    assert np.count_nonzero(got) == 1
    assert got[cur[0] > 0][0] == pytest.approx((1.5 * r_k - r_k) / r_k, abs=1e-5)
