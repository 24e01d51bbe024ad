"""The fixed-origin voxel grid against a brute-force numpy reference; growth, votes, key range."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.errors import ConfigError
from sgmos_tools.mapping.voxel_grid import VoxelGrid, key_centres, voxel_keys


def reference_means(xyz: np.ndarray, inten: np.ndarray, voxel: float) -> dict[tuple[int, ...], np.ndarray]:
    ijk = np.floor(xyz / voxel).astype(np.int64)
    uniq, inv = np.unique(ijk, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    out = {}
    for j, key in enumerate(uniq):
        sel = inv == j
        out[tuple(key)] = np.r_[xyz[sel].mean(axis=0), inten[sel].mean(), sel.sum()]
    return out


def as_dict(cloud, voxel: float) -> dict[tuple[int, ...], np.ndarray]:
    ijk = np.floor(key_centres(cloud.keys, voxel) / voxel).astype(np.int64)
    return {tuple(k): np.r_[cloud.xyz[j], cloud.intensity[j], cloud.count[j]] for j, k in enumerate(ijk)}


def test_means_match_reference_and_survive_growth() -> None:
    rng = np.random.default_rng(0)
    grid = VoxelGrid(0.25, capacity=16)  # tiny: forces several rehashes
    parts = []
    for _ in range(5):
        xyz = rng.uniform(-3, 3, (2000, 3))
        inten = rng.uniform(0, 1, 2000)
        grid.add(xyz, inten, np.zeros(2000, bool))
        parts.append((xyz, inten))
    xyz = np.concatenate([p[0] for p in parts])
    inten = np.concatenate([p[1] for p in parts])
    ref = reference_means(xyz, inten, 0.25)
    got = as_dict(grid.cloud("static"), 0.25)
    assert got.keys() == ref.keys()
    for k, v in ref.items():
        np.testing.assert_allclose(got[k], v, rtol=0, atol=1e-12)
    assert len(grid) == len(ref)


def test_origin_is_fixed_whatever_else_the_map_holds() -> None:
    """Open3D's voxel_down_sample moves its grid with the bounding box; ours must not."""
    rng = np.random.default_rng(1)
    xyz = rng.uniform(0, 1, (500, 3))
    inten = np.zeros(500)
    a = VoxelGrid(0.1)
    a.add(xyz, inten, np.zeros(500, bool))
    b = VoxelGrid(0.1)
    b.add(np.array([[-7.33, 12.01, -0.57]]), np.zeros(1), np.zeros(1, bool))  # shifts any bbox origin
    b.add(xyz, inten, np.zeros(500, bool))
    ca, cb = a.cloud("static"), b.cloud("static")
    keep = np.isin(cb.keys, ca.keys)
    assert keep.sum() == len(ca.keys) == len(cb.keys) - 1
    np.testing.assert_array_equal(cb.xyz[keep], ca.xyz)


def test_keys_floor_negative_coordinates() -> None:
    k = voxel_keys(np.array([[-0.05, 0.05, 0.0], [-0.15, 0.15, 0.0]]), 0.1)
    c = key_centres(k, 0.1)
    np.testing.assert_allclose(c, [[-0.05, 0.05, 0.05], [-0.15, 0.15, 0.05]])


def test_points_too_far_for_the_key_are_refused() -> None:
    with pytest.raises(ConfigError, match="voxel"):
        voxel_keys(np.array([[2.0e5, 0, 0]]), 0.1)


def test_static_and_moving_are_kept_apart_and_votes_take_per_scan_majority() -> None:
    grid = VoxelGrid(1.0)
    p = np.array([[0.5, 0.5, 0.5]])
    # scan 1: two static, one moving point in the voxel -> static sighting
    grid.add(np.repeat(p, 3, axis=0), np.array([1.0, 1.0, 4.0]), np.array([False, False, True]))
    # scan 2: one static, one moving -> a tie counts as a moving sighting
    grid.add(np.repeat(p, 2, axis=0), np.array([1.0, 4.0]), np.array([False, True]))
    # scan 3: moving only
    grid.add(p, np.array([4.0]), np.array([True]))
    n_static, n_moving = grid.votes()
    assert (n_static[0], n_moving[0]) == (1, 2)
    s, m = grid.counts()
    assert (s[0], m[0]) == (3, 3)
    assert grid.cloud("static").intensity[0] == pytest.approx(1.0)
    assert grid.cloud("moving").intensity[0] == pytest.approx(4.0)
    assert grid.cloud("all").intensity[0] == pytest.approx(2.5)
    assert len(grid.cloud("all", np.array([False])).keys) == 0


def test_memory_grows_with_voxels_not_with_scans() -> None:
    """Revisiting the same place for many scans must not grow the grid; new places grow it."""
    rng = np.random.default_rng(2)
    grid = VoxelGrid(0.1, votes=False)
    place = (rng.integers(0, 50, (20000, 3)) + 0.5) * 0.1  # voxel centres
    for _ in range(3):
        grid.add(place, np.zeros(20000), np.zeros(20000, bool))
    size, n = grid.nbytes, len(grid)
    for _ in range(30):
        jitter = place + rng.uniform(-0.04, 0.04, place.shape)  # new samples of the same surfaces
        grid.add(jitter, np.zeros(20000), np.zeros(20000, bool))
    assert grid.nbytes == size and len(grid) == n
    elsewhere = rng.uniform(100, 200, (200000, 3))  # new ground: the grid must grow
    grid.add(elsewhere, np.zeros(200000), np.zeros(200000, bool))
    assert grid.nbytes > size and len(grid) > 200000
    assert grid.nbytes < 200 * len(grid)  # bytes per voxel stay small (sums, counts, key, hash slots)
