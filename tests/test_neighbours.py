"""The fixed-radius grid search answers as a brute-force distance test and as Open3D's hybrid search do."""

from __future__ import annotations

import numpy as np

from sgmos_tools.mapping.neighbours import RadiusIndex


def _brute(ref: np.ndarray, q: np.ndarray, radius: float) -> np.ndarray:
    d2 = ((q[:, None, :] - ref[None, :, :]) ** 2).sum(axis=2)
    return (d2 <= radius * radius).any(axis=1)


def test_grid_search_equals_brute_force_and_open3d() -> None:
    import open3d as o3d

    rng = np.random.default_rng(5)
    ref = rng.uniform(-1.0, 1.0, (3000, 3)) * [4.0, 4.0, 0.5] + [1000.0, -300.0, 2.0]
    # queries near reference points (hits and near misses), far away, and on cell boundaries
    q = np.concatenate([
        ref[::3] + rng.normal(0.0, 0.04, (1000, 3)),
        rng.uniform(-5.0, 5.0, (2000, 3)) * [1.0, 1.0, 0.2] + [1000.0, -300.0, 2.0],
        np.array([[0.0, 0.0, 0.0], [1e7, 0.0, 0.0], [np.nan, 0.0, 0.0]]),
    ])  # fmt: skip
    for radius in (0.05, 0.3):
        got = RadiusIndex(ref, radius).within(q)
        want = _brute(ref, np.nan_to_num(q, nan=1e9), radius)
        np.testing.assert_array_equal(got, want)
        assert 100 < got.sum() < got.size - 100
        nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor(ref))
        nns.hybrid_index(radius)
        _, _, counts = nns.hybrid_search(o3d.core.Tensor(q[:-1]), radius, 1)
        np.testing.assert_array_equal(got[:-1], counts.numpy().reshape(-1) > 0)


def test_exact_distance_is_within_and_empty_inputs() -> None:
    ref = np.array([[0.0, 0.0, 0.0]])
    q = np.array([[0.25, 0.0, 0.0], [0.0, 0.0, 0.2500001], [-0.25, 0.0, 0.0]])
    np.testing.assert_array_equal(RadiusIndex(ref, 0.25).within(q), [True, False, True])
    assert RadiusIndex(np.zeros((0, 3)), 0.1).within(q).tolist() == [False] * 3
    assert RadiusIndex(ref, 0.1).within(np.zeros((0, 3))).shape == (0,)
