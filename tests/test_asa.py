"""ASA: a brute-force reference, a static scene mapped back onto itself, a moving car left different, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from asa_fixtures import CAR, GROUND, WALL, batch_inputs, kitti_images, pose, ray_cast, reference_targets
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)

from sgmos_tools import get_sensor, project
from sgmos_tools.geometry import relative_pose
from sgmos_tools.models.asa import asa, asa_targets
from sgmos_tools.sensors import Sensor

SMALL = get_sensor("hdl64-512")


@pytest.fixture(scope="module")
def kitti_pair(kitti_seq):
    """Range images of frames 0-2 at 64 x 512 and the ground-truth poses (asa_fixtures.kitti_images)."""
    return kitti_images(kitti_seq, SMALL)


def test_matches_reference_on_real_scans_batched(kitti_pair):
    images, poses = kitti_pair
    T10 = relative_pose(poses[0], poses[1])
    T21 = relative_pose(poses[1], poses[2])
    xyz, valid, T = batch_inputs([images[1], images[2]], [T10, T21])
    got = asa_targets(xyz, valid, T, SMALL).numpy()
    for b, Tb in enumerate([T10, T21]):
        want = reference_targets(xyz[b].numpy(), valid[b].numpy(), Tb, SMALL)
        np.testing.assert_array_equal(got[b], want)
    # targets of one image are unique: no duplicate-index scatter can happen
    for b in range(2):
        t = got[b][got[b] >= 0]
        assert t.size > 0.6 * valid[b].sum().item() and np.unique(t).size == t.size


def test_identity_pose_maps_every_pixel_onto_itself(kitti_pair):
    images, _ = kitti_pair
    xyz, valid, _ = batch_inputs([images[0]], [np.eye(4)])
    feats = torch.randn(1, 7, SMALL.H, SMALL.W)
    out, got = asa(feats, xyz, valid, torch.eye(4, dtype=torch.float64)[None], SMALL, return_mask=True)
    assert torch.equal(got, valid)
    assert torch.equal(out, feats * valid[:, None])


def test_collisions_nearest_then_lowest_index():
    s = Sensor("t", 16, 64, 15.0, -15.0)
    xyz = torch.zeros(1, 3, 16, 64)
    valid = torch.zeros(1, 16, 64, dtype=torch.bool)
    # three sources on the ray straight ahead: (2,3) at 10 m, (5,9) and (7,1) both at 5 m (an exact tie)
    for (r, c), d in {(2, 3): 10.0, (5, 9): 5.0, (7, 1): 5.0}.items():
        xyz[0, :, r, c] = torch.tensor([d, 0.0, 0.0])
        valid[0, r, c] = True
    # an empty pixel holding garbage must never scatter
    xyz[0, :, 0, 0] = torch.tensor([3.0, 0.0, 0.0])
    feats = torch.arange(16 * 64, dtype=torch.float32).reshape(1, 1, 16, 64) + 1
    out, got = asa(feats, xyz, valid, torch.eye(4)[None], s, return_mask=True)
    assert got.sum() == 1
    (row, col) = torch.nonzero(got[0])[0].tolist()
    assert out[0, 0, row, col] == feats[0, 0, 5, 9]  # nearest, and of the tie the lowest flat index (5*64+9)
    assert out.count_nonzero() == 1


SCENE = Sensor("t", 32, 256, 15.0, -25.0, 0.0, 80.0)
T_W_0, T_W_1 = pose(1.5, 0.2, 4.0), pose(0.0, 0.0, 0.0)  # the sensor drove 1.5 m and turned 4 degrees


def _classes_after_asa(car_prev: float | None, car_cur: float | None):
    """(classes carried from the previous scan onto the current grid, current classes, received mask, points)."""
    pts1, cls1 = ray_cast(SCENE, T_W_1, car_prev)
    pts0, cls0 = ray_cast(SCENE, T_W_0, car_cur)
    p1, p0 = project(pts1, SCENE), project(pts0, SCENE)
    onehot = np.zeros((4, SCENE.H, SCENE.W), np.float32)
    hit1 = p1.index >= 0
    onehot[cls1[p1.index[hit1]], hit1] = 1.0
    # the previous scan's points themselves, in the world frame, as a second feature set
    xyz1 = p1.image[1:4].reshape(3, -1).T.astype(np.float64)
    world1 = (xyz1 @ T_W_1[:3, :3].T + T_W_1[:3, 3]).T.reshape(3, SCENE.H, SCENE.W) * hit1
    feats = torch.from_numpy(np.concatenate([onehot, world1.astype(np.float32)]))[None]
    img1 = torch.from_numpy(p1.image)[None]
    T = torch.from_numpy(relative_pose(T_W_0, T_W_1))[None]
    out, got = asa(feats, img1[:, 1:4], img1[:, 0] > 0, T, SCENE, return_mask=True)
    hit0 = p0.index >= 0
    cur = np.zeros((SCENE.H, SCENE.W), np.int64)
    cur[hit0] = cls0[p0.index[hit0]]
    xyz0 = p0.image[1:4].reshape(3, -1).T.astype(np.float64)
    world0 = (xyz0 @ T_W_0[:3, :3].T + T_W_0[:3, 3]).T.reshape(3, SCENE.H, SCENE.W)
    gap = np.linalg.norm(out[0, 4:].numpy() - world0, axis=0)
    return out[0, :4].argmax(0).numpy(), cur, got[0].numpy(), gap


def test_static_scene_moved_by_known_pose_maps_back_onto_itself():
    moved, cur, got, gap = _classes_after_asa(None, None)
    # most current pixels receive a feature (driving forward spreads the near previous pixels, leaving holes)
    assert got[cur > 0].mean() > 0.75
    for c in (GROUND, WALL):
        here = (cur == c) & got
        assert here.sum() > 500
        assert (moved[here] == c).mean() > 0.97, c
    # the features land where the same surface is: the carried world point is near the current one
    walls = (cur == WALL) & got
    assert np.median(gap[walls]) < 0.25 and np.percentile(gap[walls], 90) < 0.6


def test_moving_car_pixels_differ_static_car_pixels_do_not():
    moved, cur, got, gap = _classes_after_asa(4.0, 9.0)  # meanwhile the car drove 5 m
    car = (cur == CAR) & got
    assert car.sum() > 30
    # where the old and new car overlap in azimuth the old car's features land, but from another surface
    assert np.percentile(gap[car], 10) > 1.0
    moved, cur, got, gap = _classes_after_asa(4.0, 14.0)  # a faster car, no overlap in azimuth
    car = (cur == CAR) & got
    assert car.sum() > 15
    assert (moved[car] == CAR).mean() < 0.1
    assert np.percentile(gap[car], 10) > 2.0
    # the same car parked where it is now: its pixels carry the car class and the same surface
    moved, cur, got, gap = _classes_after_asa(9.0, 9.0)
    parked = (cur == CAR) & got
    assert (moved[parked] == CAR).mean() > 0.8  # edge pixels see past the car from the other viewpoint
    assert np.median(gap[parked]) < 0.25


def test_deterministic_over_runs_and_threads(kitti_pair):
    images, poses = kitti_pair
    xyz, valid, T = batch_inputs(
        [images[1], images[2]], [relative_pose(poses[0], poses[1]), relative_pose(poses[0], poses[2])]
    )
    feats = torch.rand(2, 20, SMALL.H, SMALL.W, generator=torch.Generator().manual_seed(0))
    first = asa(feats, xyz, valid, T, SMALL)
    threads = torch.get_num_threads()
    try:
        for n in (1, 2, 1, 2):
            torch.set_num_threads(n)
            assert torch.equal(asa(feats, xyz, valid, T, SMALL), first)
    finally:
        torch.set_num_threads(threads)
    # float32 poses give the same targets as float64 poses when the values are representable
    assert torch.equal(asa(feats, xyz, valid, T.float().double(), SMALL), asa(feats, xyz, valid, T.float(), SMALL))
