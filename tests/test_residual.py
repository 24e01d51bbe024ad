"""LMNet residual images: the numba (preprocessing) and torch (training-time) versions agree pixel for pixel, and
both match a plain numpy reference written from the definition, on real KITTI scans with their real poses."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from network_fixtures import kitti_scan_pair, one_torch_thread  # noqa: F401 (autouse)
from projection_reference import reference_project

from sgmos_tools import get_sensor, project
from sgmos_tools.models.residual import residual_images
from sgmos_tools.projection.residual import residual_stack

SENSOR = get_sensor("hdl64")  # the full 64 x 2048 image of the paper


def reference_residual(cur: np.ndarray, prev_points: np.ndarray, T: np.ndarray, signed: bool = False) -> np.ndarray:
    """|r0 - r_k->0| / r0 where both images have a point, else 0; r_k->0 from the previous scan's winners; signed:
    (r_k->0 - r0) / r0, at most 1 (the method's clip; the lower bound -1 holds by itself)."""
    prev_img = reference_project(prev_points, SENSOR)[0]
    keep = prev_img[0] > 0
    xyz = prev_img[1:4, keep].T.astype(np.float64)
    moved = (xyz @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
    pts = np.concatenate([moved, np.zeros((len(moved), 1), np.float32)], axis=1)
    rk0 = reference_project(pts, SENSOR)[0][0]
    r0 = cur[0]
    out = np.zeros_like(r0)
    both = (r0 > 0) & (rk0 > 0)
    if signed:
        out[both] = np.minimum((rk0[both] - r0[both]) / r0[both], 1)
    else:
        out[both] = np.abs(r0[both] - rk0[both]) / r0[both]
    return out


@pytest.fixture(scope="module")
def kitti_scans(kitti_seq):
    return kitti_scan_pair(kitti_seq, SENSOR)


def test_numba_and_torch_residuals_agree_on_real_scans(kitti_scans) -> None:
    _, ranges, rel = kitti_scans
    cpu = residual_stack(ranges, rel, 2, SENSOR)
    gpu_path = residual_images(torch.from_numpy(ranges)[None], torch.from_numpy(rel)[None], 2, SENSOR)[0].numpy()
    assert cpu.shape == (2, 64, 2048) and cpu.dtype == np.float32
    np.testing.assert_array_equal(gpu_path, cpu)


def test_numba_and_torch_signed_residuals_agree_on_real_scans(kitti_scans) -> None:
    _, ranges, rel = kitti_scans
    cpu = residual_stack(ranges, rel, 2, SENSOR, signed=True)
    t = residual_images(torch.from_numpy(ranges)[None], torch.from_numpy(rel)[None], 2, SENSOR, signed=True)[0]
    np.testing.assert_array_equal(t.numpy(), cpu)
    assert cpu.min() < -0.1 and cpu.max() == 1.0  # both sides occur on a real street, and the clip is reached


def test_signed_residuals_match_the_definition(kitti_scans) -> None:
    points, ranges, rel = kitti_scans
    got = residual_stack(ranges, rel, 2, SENSOR, signed=True)
    unsigned = residual_stack(ranges, rel, 2, SENSOR)
    for k in range(2):
        want = reference_residual(ranges[0], points[k + 1], rel[k], signed=True)
        assert np.isclose(got[k], want, rtol=1e-6, atol=1e-7).mean() > 0.999
        # where nothing was clipped the unsigned residual is the signed one's size
        free = got[k] < 1
        np.testing.assert_allclose(np.abs(got[k][free]), unsigned[k][free], rtol=1e-6, atol=1e-7)


def test_signed_residual_is_positive_where_something_moved_in_front() -> None:
    """A wall 20 m ahead; in the current scan a box stands at 10 m in front of part of it: the box's pixels read
    (20 - 10) / 10 = +1 against the earlier scan, and the earlier scan read against the current one -0.5 there."""
    az = np.radians(np.linspace(-20, 20, 400))
    el = np.radians(np.linspace(-10, 2, 60))
    A, E = np.meshgrid(az, el)
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    wall = d * (20.0 / d[:, :1])  # the plane x = 20
    box = np.abs(np.degrees(np.arctan2(d[:, 1], d[:, 0]))) < 5
    cur = wall.copy()
    cur[box] = d[box] * (10.0 / d[box, :1])  # the plane x = 10 where the box is
    imgs = [project(np.concatenate([p, np.zeros((len(p), 1))], 1).astype(np.float32), SENSOR).image
            for p in (cur, wall)]  # fmt: skip
    res = residual_stack(np.stack(imgs), np.eye(4)[None], 1, SENSOR, signed=True)[0]
    back = residual_stack(np.stack(imgs[::-1]), np.eye(4)[None], 1, SENSOR, signed=True)[0]
    hit = imgs[0][0] > 0
    near = hit & (imgs[0][0] < 15)
    assert near.sum() > 100 and (hit & ~near).sum() > 100
    np.testing.assert_allclose(res[near], 1.0, atol=0.02)
    np.testing.assert_allclose(res[hit & ~near], 0.0, atol=1e-4)
    np.testing.assert_allclose(back[near], -0.5, atol=0.02)


def test_residuals_match_the_definition(kitti_scans) -> None:
    points, ranges, rel = kitti_scans
    got = residual_stack(ranges, rel, 2, SENSOR)
    for k in range(2):
        want = reference_residual(ranges[0], points[k + 1], rel[k])
        # matmul and elementwise transforms round differently in the last float64 bit: a few edge pixels may move
        same = np.isclose(got[k], want, rtol=1e-6, atol=1e-7)
        assert same.mean() > 0.999
        valid = ranges[0, 0] > 0
        seen = np.count_nonzero(got[k][valid]) / np.count_nonzero(valid)
        assert seen > (0.65, 0.5)[k]  # seen by both: measured 71 % one frame back, 57 % three frames back
    # moved by the real pose (2.6 m, three frames back), the static scene lines up: measured mean residual 0.055,
    # against 0.106 not moved and 0.168 moved the wrong way
    m_pose = got[1][got[1] > 0].mean()
    for wrong in (np.eye(4), np.linalg.inv(rel[1])):
        res = residual_stack(ranges[[0, 2]], wrong[None], 1, SENSOR)[0]
        assert m_pose < 0.7 * res[res > 0].mean()


def test_empty_pixels_give_zero_and_identity_gives_zero() -> None:
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(-30, 30, (20000, 3)), rng.uniform(0, 1, (20000, 1))], 1).astype(np.float32)
    img = project(pts, SENSOR).image
    ranges = np.stack([img, img])
    res = residual_stack(ranges, np.eye(4)[None], 1, SENSOR)
    assert np.all(res == 0)  # the same scan, not moved: every pixel lands on itself
    empty = img.copy()
    empty[0] = -1
    assert np.all(residual_stack(np.stack([img, empty]), np.eye(4)[None], 1, SENSOR) == 0)
