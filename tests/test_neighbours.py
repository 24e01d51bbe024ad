"""The fixed-radius grid search answers as a brute-force distance test and as Open3D's hybrid search do."""

from __future__ import annotations

import numpy as np
import pytest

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


def _case(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    ref = rng.uniform(-1.0, 1.0, (2000, 3)) * [3.0, 3.0, 0.4] + [-50.0, 20.0, 1.0]
    centre = np.array([-50.0, 20.0, 1.0])
    q = np.concatenate([ref[::4] + rng.normal(0.0, 0.03, (500, 3)), rng.uniform(-3.0, 3.0, (1500, 3)) + centre])
    return ref, q


def test_dilated_index_answers_as_the_plain_one_and_brute_force() -> None:
    ref, q = _case(11)
    q = np.concatenate([q, [[np.nan, 0.0, 0.0], [1e9, 1e9, 1e9], [-1e9, 0.0, 0.0]]])
    for radius in (0.05, 0.2):
        want = _brute(ref, np.nan_to_num(q, nan=1e12), radius)
        np.testing.assert_array_equal(RadiusIndex(ref, radius, dilated=True).within(q), want)
        np.testing.assert_array_equal(RadiusIndex(ref, radius).within(q), want)
        assert 50 < want.sum() < want.size - 50


def test_nearest_query_and_min_squared_distance_equal_brute_force() -> None:
    ref, q = _case(12)
    q = np.concatenate([q, q[:40]])  # exact duplicates: the lower query index must win the tie
    radius = 0.06
    d2 = ((ref[:, None, :] - q[None, :, :]) ** 2).sum(axis=2)  # (ref, query), the kernels' own sum order
    d2 = np.where(d2 <= radius * radius, d2, np.inf)
    want_d2, want_i = d2.min(axis=1), np.where(np.isfinite(d2.min(axis=1)), d2.argmin(axis=1), -1)
    index = RadiusIndex(ref, radius)
    got_d2, got_i = index.nearest_query(q)
    np.testing.assert_array_equal(got_d2, want_d2)
    np.testing.assert_array_equal(got_i, want_i)
    assert 100 < np.isfinite(want_d2).sum() < ref.shape[0] - 100
    out = np.full(ref.shape[0], np.inf)
    for part in np.array_split(q, 3):  # scan by scan, as evaluate-map's second pass does
        RadiusIndex(ref, radius, dilated=True).min_squared_distance(part, out)
    np.testing.assert_array_equal(out, want_d2)


def test_point_bounds_equal_numpy_min_and_max_in_the_input_dtype() -> None:
    from sgmos_tools.mapping.neighbours import point_bounds

    rng = np.random.default_rng(5)
    for dtype in (np.float32, np.float64):
        pts = (rng.normal(size=(20_001, 3)) * [50.0, 30.0, 3.0]).astype(dtype)
        pts[7] = [-1e4, 2e4, -3.5]  # extremes anywhere, including a row that is both a min and a max
        lo, hi = point_bounds(pts)
        assert lo.dtype == dtype and hi.dtype == dtype
        np.testing.assert_array_equal(lo, np.min(pts, axis=0))
        np.testing.assert_array_equal(hi, np.max(pts, axis=0))
    one = np.array([[1.0, -2.0, 3.0]])
    np.testing.assert_array_equal(point_bounds(one)[0], one[0])
    np.testing.assert_array_equal(point_bounds(one)[1], one[0])
    with pytest.raises(ValueError):
        point_bounds(np.zeros((0, 3)))


def test_float32_points_are_searched_at_their_exact_float64_values() -> None:
    # a map file's float32 points stay float32 in the index; each distance must still be the float64 distance of
    # the stored values, so a query exactly `radius` away in float64 is within, and one a hair further is not
    ref32 = (np.random.default_rng(8).uniform(-1.0, 1.0, (2000, 3)) * [3.0, 3.0, 0.4] + [-50.0, 20.0, 1.0]).astype(
        np.float32
    )
    ref64 = ref32.astype(np.float64)
    radius = 0.125  # a power of two: p + radius is exact in float64 for these magnitudes
    edge = ref64[:50] + np.array([radius, 0.0, 0.0])
    past = ref64[50:100] + np.array([radius + 1e-9, 0.0, 0.0])  # lost if the sum were done in float32
    _, q = _case(13)
    q = np.concatenate([edge, past, q])
    want = _brute(ref64, q, radius)
    assert want[:50].all()
    index = RadiusIndex(ref32, radius)
    np.testing.assert_array_equal(index.within(q), want)
    np.testing.assert_array_equal(index.within(q), RadiusIndex(ref64, radius).within(q))
    assert index._ref.dtype == np.float32  # the stored copy is the input's width
    d2_32, i_32 = index.nearest_query(q)
    d2_64, i_64 = RadiusIndex(ref64, radius).nearest_query(q)
    np.testing.assert_array_equal(d2_32, d2_64)
    np.testing.assert_array_equal(i_32, i_64)


def test_a_table_that_grows_past_its_first_size_answers_on_a_lattice() -> None:
    # 6,000 points 0.25 m apart, each alone in a 0.1 m cell: the table starts sized for a quarter of the points
    # and must double twice. On a lattice the answers are known without the index: a query 0.09 m from a lattice
    # point along x is within 0.1 of it, one 0.12 m along x is 0.13 m from the next: within no point
    radius, step = 0.1, 0.25
    g = np.stack(np.meshgrid(np.arange(30), np.arange(20), np.arange(10), indexing="ij"), axis=-1).reshape(-1, 3)
    ref = g * step + [12.3, -4.56, 0.789]
    rng = np.random.default_rng(2)
    pick = rng.permutation(ref.shape[0])
    ref = ref[pick]  # no spatial order: cells arrive scattered over the table
    near = ref + np.array([0.09, 0.0, 0.0])
    far = ref + np.array([0.12, 0.0, 0.0])
    index = RadiusIndex(ref, radius)
    assert index._keys.size == ref.shape[0]
    assert index._table.size >= 2 * ref.shape[0]  # grew: it began with 2 * 6000 / 4 rounded to 4096 slots
    assert index.within(near).all()
    assert not index.within(far).any()
    d2, idx = index.nearest_query(near)
    np.testing.assert_allclose(d2, 0.09**2, rtol=1e-9)
    np.testing.assert_array_equal(idx, np.arange(ref.shape[0]))
