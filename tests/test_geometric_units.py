"""Unit tests of the geometric detector's parts: the signed visibility test, normals, parameters, neighbours."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.detect import GeometricParams, neighbours
from sgmos_tools.detect.grow import grow_region
from sgmos_tools.detect.normals import range_image_normals
from sgmos_tools.detect.visibility import FREE, HIT, NONE, classify
from sgmos_tools.errors import ConfigError
from sgmos_tools.projection import project
from sgmos_tools.sensors import get_sensor

SENSOR = get_sensor("hdl64-512")
P = GeometricParams()


def _classify(xyz, query, normals=None, T=None):
    xyz = np.atleast_2d(np.asarray(xyz, dtype=np.float64))
    if normals is None:
        normals = -xyz / np.linalg.norm(xyz, axis=1, keepdims=True)  # facing the sensor
    return classify(
        xyz,
        np.asarray(normals, dtype=np.float32),
        np.ones(len(xyz), dtype=bool),
        np.eye(4) if T is None else T,
        query,
        SENSOR,
        half_rows=P.window_rows,
        half_cols=P.window_cols,
        tau0=P.tau0,
        tau_rel=P.tau_rel,
        beam_scale=P.beam_scale,
        max_incidence=P.max_incidence,
        default_incidence=P.default_incidence,
        ego_range=P.ego_range,
    )


def _image(value: float) -> np.ndarray:
    return np.full((SENSOR.H, SENSOR.W), value, dtype=np.float32)


def test_beam_beyond_is_free_within_tau_is_hit_nearer_is_none():
    p = [10.0, 0.0, -0.5]
    assert _classify(p, _image(20.0))[0] == FREE
    assert _classify(p, _image(10.1))[0] == HIT
    assert _classify(p, _image(5.0))[0] == NONE  # occluded: no evidence either way


def test_threshold_grows_with_range_and_incidence():
    assert _classify([10.0, 0.0, -0.5], _image(10.5))[0] == FREE
    assert _classify([40.0, 0.0, -0.5], _image(40.5))[0] == HIT  # tau_rel * r: pose noise grows with range
    oblique = np.array([[-np.cos(1.0), np.sin(1.0), 0.0]], dtype=np.float32)  # 57 degrees off the ray
    assert _classify([10.0, 0.0, -0.5], _image(10.5), normals=oblique)[0] == HIT


def test_missing_returns_are_never_free():
    p = np.array([10.0, 0.0, -0.5])
    img = _image(30.0)
    assert _classify(p, img)[0] == FREE
    assert _classify(p, _image(-1.0))[0] == NONE
    # one empty pixel in the 3x3 window is enough to withhold the vote
    pr = project(np.array([[*p, 0.0]], dtype=np.float32), SENSOR)
    img[pr.row[0] + 1, pr.col[0]] = -1.0
    assert _classify(p, img)[0] == NONE


def test_window_min_protects_edges_from_pose_noise():
    p = np.array([10.0, 0.0, -0.5])
    img = _image(30.0)
    pr = project(np.array([[*p, 0.0]], dtype=np.float32), SENSOR)
    img[pr.row[0], pr.col[0] + 1] = 9.0  # the neighbouring beam still hits the object
    assert _classify(p, img)[0] != FREE


def test_dense_scans_widen_the_column_window_only_for_far_points():
    """A dense scan tests with no column window, except from ``dense_wide_from`` on: there a pole whose return in
    the other scan fell in the next column (pose error across a pixel edge grows with range) is still a hit."""

    def state(xyz: list[float], background: float, wide_from: float) -> int:
        p = np.array([xyz])
        img = _image(background)
        pr = project(np.array([[*xyz, 0.0]], dtype=np.float32), SENSOR)
        img[pr.row[0], (pr.col[0] + 1) % SENSOR.W] = np.float32(np.linalg.norm(xyz))  # the pole, one column over
        kw = {k: getattr(P, k) for k in ("tau0", "tau_rel", "beam_scale", "max_incidence", "default_incidence")}
        normals = (-p / np.linalg.norm(p)).astype(np.float32)
        return int(classify(p, normals, np.ones(1, bool), np.eye(4), img, SENSOR, half_rows=P.window_rows,
                            half_cols=0, ego_range=P.ego_range, wide_from=wide_from, **kw)[0])  # fmt: skip

    far, near = [60.0, 0.0, -1.5], [20.0, 0.0, -0.5]
    assert state(far, 90.0, np.inf) == FREE  # no window: the background behind the pole's pixel
    assert state(far, 90.0, 50.0) == HIT
    assert state(near, 40.0, 50.0) == FREE  # close points keep the sharp window (close movers)
    assert GeometricParams().dense_wide_from == 50.0


def test_grazing_ego_and_outside_field_of_view_give_no_free_vote():
    p = np.array([[10.0, 0.0, -0.5]])
    along_ray = np.array([[0.05, 0.0, 1.0]], dtype=np.float32) / np.float32(np.hypot(0.05, 1.0))
    # a surface seen edge-on: its normal exactly across the ray (90 degrees' incidence, beyond max_incidence)
    assert _classify(p, _image(30.0), normals=along_ray)[0] == NONE
    roof = np.array([[0.0, 0.0, 1.0]], dtype=np.float32)  # level, seen 87 degrees off its normal: a passing car's roof
    assert _classify(p, _image(30.0), normals=roof)[0] == FREE  # seen through: evidence (issue 22)
    assert _classify([1.0, 0.0, -0.2], _image(30.0))[0] == NONE  # inside the ego range
    assert _classify([10.0, 0.0, 8.0], _image(30.0))[0] == NONE  # 38 degrees up: above the field of view


def test_pose_moves_points_into_the_query_frame():
    T = np.eye(4)
    T[0, 3] = -5.0  # the query sensor stands 5 m further along x: the point is 5 m from it
    p = [10.0, 0.0, -0.5]
    assert _classify(p, _image(5.02), T=T)[0] == HIT
    assert _classify(p, _image(10.0), T=T)[0] == FREE


def test_normals_are_signed_away_from_the_sensor():
    """Normals are perpendicular to a surface and all point the same way: away from the sensor (the cross product's
    order; the detector uses |cos| only). Flat ground below: -z; a wall ahead at x = 10: +x. Signed, no abs()."""
    xs, ys = np.meshgrid(np.linspace(-30, 30, 300), np.linspace(-30, 30, 300))
    pts = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, -1.73), np.zeros(xs.size)], 1).astype(np.float32)
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 3]
    n = range_image_normals(project(pts, SENSOR).image)
    ok = ~np.isnan(n[..., 0])
    assert ok.sum() > 1000
    # measured (deterministic grid): 9404 of 9436 ground normals (99.66 %) have z < -0.99; 32 (0.34 %, in rows 27,
    # 29 and 63, where the row neighbour falls back across a gap) point up: harmless, the detector uses |cos|
    assert (n[ok][:, 2] < -0.99).mean() > 0.995
    assert (n[ok][:, 2] > 0).mean() < 0.005
    ys2, zs = np.meshgrid(np.linspace(-10, 10, 400), np.linspace(-1.5, 2, 100))
    wall = np.stack([np.full(ys2.size, 10.0), ys2.ravel(), zs.ravel(), np.zeros(ys2.size)], 1).astype(np.float32)
    nw = range_image_normals(project(wall, SENSOR).image)
    okw = ~np.isnan(nw[..., 0])
    assert okw.sum() > 500
    assert (nw[okw][:, 0] > 0.99).mean() > 0.99 and not (nw[okw][:, 0] < 0).any()


def test_grow_follows_similar_range_and_stops_at_blocked_or_jumps():
    rng = np.full((8, 16), 10.0, dtype=np.float32)
    rng[:, 8:] = 20.0  # another surface
    seeds = np.zeros_like(rng, dtype=bool)
    seeds[4, 2] = True
    blocked = np.zeros_like(seeds)
    blocked[:, 5] = True
    grown = grow_region(rng, seeds, blocked, tau0=0.2, rel=0.0, steps=0)
    assert grown[:, :5].all()
    assert not grown[:, 5:8].any() and not grown[:, 8:].any()
    assert grow_region(rng, seeds, blocked, tau0=0.2, rel=0.0, steps=1).sum() == 9


def test_params_reject_unknown_and_bad_values():
    with pytest.raises(ConfigError, match="tau_0"):
        GeometricParams.from_kwargs(tau_0=0.3)
    with pytest.raises(ConfigError):
        GeometricParams(free_ratio=1.5)
    assert GeometricParams.from_kwargs(near=3).near == 3


def test_neighbours_past_future_and_sparse_far():
    p = GeometricParams(near=2, far=10, far_step=5)
    assert neighbours(20, 100, p) == [10, 15, 18, 19, 21, 22, 25, 30]
    assert neighbours(0, 4, p) == [1, 2]


def test_command_line_overrides_are_typed_and_checked():
    from sgmos_tools.detect import parse_overrides

    d = parse_overrides(["near=15", "vote_from=1,5", "grow=false", "tau0=0.3"])
    assert d == {"near": 15, "vote_from": (1, 5), "grow": False, "tau0": 0.3}
    assert GeometricParams.from_kwargs(**d).vote_from == (1, 5)
    for bad in (["nearr=3"], ["near"], ["near=x"], ["grow=maybe"]):
        with pytest.raises(ConfigError):
            parse_overrides(bad)


def test_pose_refinement_recovers_a_perturbed_pose():
    from sgmos_tools.detect.refine import coarse_image, refine_pose
    from sgmos_tools.sim import Simulator, build_scene

    sensor = get_sensor("hdl64")
    points, _, _ = Simulator(build_scene(seed=0), "hdl64").render(5)
    image, coarse_sensor = coarse_image(project(points, sensor).image, sensor)
    assert coarse_sensor.W == 512 and image.shape == (5, 64, 512)
    xyz = points[:, :3].astype(np.float64)
    r = np.linalg.norm(xyz, axis=1)
    xyz = xyz[(r > 2.5) & (r < 60)][::20]
    a = np.radians(0.5)
    wrong = np.eye(4)
    wrong[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    wrong[:3, 3] = [0.4, -0.15, 0.05]
    fixed, inliers = refine_pose(xyz, wrong, image, range_image_normals(image), coarse_sensor)
    assert inliers > 1000
    assert np.linalg.norm(fixed[:3, 3]) < 0.03
    assert np.abs(fixed[:3, :3] - np.eye(3)).max() < np.radians(0.1)


def test_compiled_refinement_equals_the_numpy_steps():
    # the compiled normal equations are the numpy step written as a loop: same pose to rounding
    from sgmos_tools.detect.refine import coarse_image, refine_pose, refine_pose_numpy
    from sgmos_tools.sim import Simulator, build_scene

    sensor = get_sensor("hdl64")
    sim = Simulator(build_scene(seed=3), "hdl64")
    image, coarse_sensor = coarse_image(project(sim.render(8)[0], sensor).image, sensor)
    xyz = sim.render(6)[0][:, :3].astype(np.float64)[::40]
    wrong = np.eye(4)
    wrong[:3, 3] = [1.2, 0.2, -0.03]  # about two scans of driving, plus an error
    normals = range_image_normals(image)
    fast, n_fast = refine_pose(xyz, wrong, image, normals, coarse_sensor)
    slow, n_slow = refine_pose_numpy(xyz, wrong, image, normals, coarse_sensor)
    assert n_fast == n_slow > 500
    np.testing.assert_allclose(fast, slow, atol=1e-9)
    assert np.abs(fast - wrong).max() > 1e-3  # the step did move the pose


def test_compiled_normals_equal_the_numpy_form():
    # same pixels get a normal, same values to one float32 step (the compiled loop rounds the float64 sums in
    # another order than numpy's whole-array operations: measured at most 6e-8)
    from sgmos_tools.detect.normals import range_image_normals_numpy
    from sgmos_tools.sim import Simulator, build_scene

    for preset in ("hdl64-512", "vlp16"):
        sensor = get_sensor(preset)
        image = project(Simulator(build_scene(seed=4), preset).render(3)[0], sensor).image
        fast, ref = range_image_normals(image), range_image_normals_numpy(image)
        assert fast.dtype == ref.dtype == np.float32
        assert np.isfinite(ref).all(axis=-1).mean() > 0.5  # most pixels have a normal
        np.testing.assert_array_equal(np.isnan(fast), np.isnan(ref))
        np.testing.assert_allclose(fast, ref, rtol=0, atol=2e-7)


def test_point_geometry_equals_numpy_norm_and_gather():
    # the detector's per-point range and normal: numpy's row norm to the last bit (the active mask and the
    # growth's range test compare it), the pixel's normal on the image and NaN off it
    from sgmos_tools.detect.normals import point_geometry

    rng = np.random.default_rng(9)
    n, H, W = 5000, 16, 64
    xyz = rng.normal(size=(n, 3)) * [30.0, 30.0, 2.0]
    row = rng.integers(-1, H, n).astype(np.int32)  # -1: off the image
    col = rng.integers(0, W, n).astype(np.int32)
    img = rng.normal(size=(H, W, 3)).astype(np.float32)
    img[3, 5] = np.nan
    row[:4], col[:4] = 3, 5
    r, normals = point_geometry(xyz, row, col, img)
    np.testing.assert_array_equal(r, np.linalg.norm(xyz, axis=1))
    on = row >= 0
    assert normals.dtype == np.float32 and 0 < on.sum() < n
    np.testing.assert_array_equal(normals[on], img[row[on], col[on]])
    assert np.isnan(normals[~on]).all() and np.isnan(normals[:4]).all()
    with pytest.raises(ValueError):
        point_geometry(xyz, np.full(n, H, np.int32), col, img)


def test_fused_counts_take_the_reference_pixel_on_pixel_edges():
    """Points exactly on pixel edges (of the extended field the test projects with) against a checkerboard of
    HIT / FREE / empty pixels and a one-pixel window: a pixel off by one changes the state, so the fused kernel's
    vectorised angles (left to libm within GUARD of an edge) must give exactly the per-pair libm counts."""
    from sgmos_tools.detect.visibility import count_states, extended_fov

    up, down, h_ext = extended_fov(SENSOR)
    cols = np.arange(0, SENSOR.W, 7)
    rows = np.arange(2, h_ext - 1, 3)
    c, v = np.meshgrid(cols.astype(np.float64), rows.astype(np.float64))
    yaw = np.pi * (1.0 - 2.0 * c.ravel() / SENSOR.W)
    pitch = down + (1.0 - v.ravel() / h_ext) * (up - down)
    r = 12.0
    xyz = np.stack([r * np.cos(pitch) * np.cos(yaw), r * np.cos(pitch) * np.sin(yaw), r * np.sin(pitch)], axis=1)
    # the continuous coordinates before the floor: most points sit within 1e-9 px of an edge
    u_cont = 0.5 * (1.0 - np.arctan2(xyz[:, 1], xyz[:, 0]) / np.pi) * SENSOR.W
    assert np.mean(np.abs(u_cont - np.round(u_cont)) < 1e-9) > 0.5
    normals = (-xyz / np.linalg.norm(xyz, axis=1, keepdims=True)).astype(np.float32)
    active = np.ones(len(xyz), dtype=bool)
    rr, cc = np.meshgrid(np.arange(SENSOR.H), np.arange(SENSOR.W), indexing="ij")
    checker = np.where((rr + cc) % 3 == 0, 12.0, np.where((rr + cc) % 3 == 1, 40.0, -1.0)).astype(np.float32)
    Ts = np.stack([np.eye(4), np.eye(4)])
    Ts[1, :3, 3] = [0.0, 0.0, 1e-13]  # a translation too small to move a point off its edge by a GUARD
    images = np.stack([checker, np.roll(checker, 1, axis=1)])
    kw = dict(half_rows=0, half_cols=0, tau0=P.tau0, tau_rel=P.tau_rel, beam_scale=P.beam_scale,
              max_incidence=P.max_incidence, default_incidence=P.default_incidence, ego_range=P.ego_range)  # fmt: skip
    n_free, n_hit = count_states(xyz, normals, active, Ts, images, np.array([1, 1]), 1, SENSOR, **kw)
    states = np.stack([classify(xyz, normals, active, Ts[k], images[k], SENSOR, **kw) for k in range(2)])
    np.testing.assert_array_equal(n_free[0], (states == FREE).sum(0))
    np.testing.assert_array_equal(n_hit[0], (states == HIT).sum(0))
    assert (states == FREE).any() and (states == HIT).any() and (states == NONE).any()


def test_pixel_order_equals_lexsort_with_ties():
    """The refinement sample's order: by pixel, then range, then position, as np.lexsort (ties included)."""
    from sgmos_tools.detect.sample import pixel_order
    from sgmos_tools.errors import InputError

    rng = np.random.default_rng(3)
    n, H, W = 5000, 4, 16  # ~78 points a pixel, ranges from 5 values: many ties of both kinds
    row, col = rng.integers(0, H, n), rng.integers(0, W, n)
    r = rng.integers(0, 5, n).astype(np.float64)
    np.testing.assert_array_equal(pixel_order(row, col, r, H, W), np.lexsort((r, col, row)))
    assert pixel_order(row[:0], col[:0], r[:0], H, W).size == 0
    with pytest.raises(InputError):
        pixel_order(row, col + W, r, H, W)
    with pytest.raises(InputError):
        pixel_order(row, col, np.where(r > 3, np.nan, r), H, W)
