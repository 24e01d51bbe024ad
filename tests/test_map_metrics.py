"""MapScorer (SA / DA / AA / HA, ghosts, DA_nn) against a brute-force numpy reference and hand-counted cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgmos_tools.evaluation.map import BENCHMARK_RADIUS, MapScorer


def brute_force(map_xyz: np.ndarray, scans: list[tuple[np.ndarray, np.ndarray]], radius: float, slack: float) -> dict:
    """The benchmark rule and the ghost attribution written out with all pairwise distances."""
    gt = np.concatenate([s[0] for s in scans])
    dyn = np.concatenate([s[1] for s in scans])
    d = np.linalg.norm(gt[:, None, :] - map_xyz[None, :, :], axis=2)  # (gt, map)
    kept = (d <= radius).any(axis=1)
    static, dynamic = int((~dyn).sum()), int(dyn.sum())
    sa = 100.0 * (kept & ~dyn).sum() / static
    da = 100.0 * (dynamic - (kept & dyn).sum()) / dynamic
    d_dyn = np.where(dyn[:, None], d, np.inf).min(axis=0)
    i_dyn = np.where(dyn[:, None], d, np.inf).argmin(axis=0)
    d_sta = np.where(~dyn[:, None], d, np.inf).min(axis=0)
    ghost = (d_dyn <= radius) & (d_dyn + slack < d_sta)
    credited = np.unique(i_dyn[ghost]).size
    return {
        "SA": sa,
        "DA": da,
        "AA": math.sqrt(sa * da),
        "HA": 2 * sa * da / (sa + da),
        "static_points": static,
        "static_kept": int((kept & ~dyn).sum()),
        "dynamic_points": dynamic,
        "dynamic_kept": int((kept & dyn).sum()),
        "DA_nn": 100.0 * (dynamic - credited) / dynamic,
        "ghost_map_points": int(ghost.sum()),
    }


def score(map_xyz: np.ndarray, scans: list, radius: float = BENCHMARK_RADIUS, voxel: float = 0.0) -> dict:
    s = MapScorer(map_xyz, radius, voxel=voxel)
    for xyz, dyn in scans:
        s.add(xyz, dyn)
    if s.needs_second_pass:
        for xyz, dyn in scans:
            s.add_static(xyz[~dyn])
    return s.result()


def random_case(seed: int) -> tuple[np.ndarray, list]:
    """Ground-truth points on a 0.2 m grid (so no distance sits on the 5 cm radius) in two scans, 30 % dynamic,
    and a map of some of them moved by 0..4 cm plus strays; distances differ from the radius by > 1 mm."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(np.arange(12), np.arange(10), np.arange(3)), -1).reshape(-1, 3) * 0.2
    dyn = rng.random(len(grid)) < 0.3
    pick = rng.random(len(grid)) < 0.6
    jitter = rng.normal(size=(pick.sum(), 3))
    jitter *= (rng.uniform(0.0, 0.04, pick.sum()) / np.linalg.norm(jitter, axis=1))[:, None]
    strays = rng.uniform(0, 2.4, (40, 3))
    map_xyz = np.concatenate([grid[pick] + jitter, strays])
    d = np.linalg.norm(grid[:, None] - map_xyz[None], axis=2)
    map_xyz = map_xyz[(np.abs(d - BENCHMARK_RADIUS) > 1e-3).all(axis=0)]
    half = len(grid) // 2
    return map_xyz, [(grid[:half], dyn[:half]), (grid[half:], dyn[half:])]


@pytest.mark.parametrize("voxel", [0.0, 0.02])
@pytest.mark.parametrize("seed", range(3))
def test_matches_brute_force(seed: int, voxel: float) -> None:
    map_xyz, scans = random_case(seed)
    got = score(map_xyz, scans, voxel=voxel)
    want = brute_force(map_xyz, scans, BENCHMARK_RADIUS, 0.5 * math.sqrt(3) * voxel)
    assert want["ghost_map_points"] > 0 and 0 < want["dynamic_kept"] < want["dynamic_points"]
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12), k


def test_hand_counted_case() -> None:
    """Two static and two dynamic points; the map holds one static point, one ghost and one point nearer the static
    neighbour of a dynamic point."""
    gt = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1.03, 0, 0]], dtype=np.float64)
    dyn = np.array([False, False, True, True])
    map_xyz = np.array([[0.0, 0.0, 0.01], [0.0, 1.02, 0.0], [1.005, 0, 0]])
    e = score(map_xyz, [(gt, dyn)])
    assert (e["static_points"], e["static_kept"], e["dynamic_points"], e["dynamic_kept"]) == (2, 2, 2, 2)
    assert e["SA"] == 100.0 and e["DA"] == 0.0 and e["AA"] == 0.0 and e["HA"] == 0.0
    # map point 1 is a ghost of dynamic point 2; map point 2 lies nearer static point 1 than dynamic point 3
    assert e["ghost_map_points"] == 1 and e["DA_nn"] == 50.0


def test_voxel_slack_credits_only_clearly_nearer_dynamic_points() -> None:
    gt = np.array([[0, 0, 0], [0.03, 0, 0]], dtype=np.float64)
    dyn = np.array([True, False])
    map_xyz = np.array([[0.01, 0.0, 0.0]])  # 1 cm from the dynamic point, 2 cm from the static one
    assert score(map_xyz, [(gt, dyn)], voxel=0.0)["ghost_map_points"] == 1
    default = MapScorer(map_xyz)  # a raw map by default: no slack, the benchmark radius
    default.add(gt, dyn)
    assert default.needs_second_pass
    default.add_static(gt[~dyn])
    assert default.result()["ghost_map_points"] == 1 and default.radius == 0.05
    # a 0.02 m voxel's slack is 1.73 cm: 1 + 1.73 > 2, so the point may be the static point's voxel mean
    assert score(map_xyz, [(gt, dyn)], voxel=0.02)["ghost_map_points"] == 0
    assert score(map_xyz, [(gt, dyn)], voxel=0.01)["ghost_map_points"] == 1  # 1 + 0.87 < 2


def test_classes_without_points_give_none() -> None:
    only_static = score(np.zeros((1, 3)), [(np.zeros((3, 3)), np.zeros(3, bool))])
    assert only_static["SA"] == 100.0 and only_static["DA"] is None and only_static["AA"] is None
    assert only_static["HA"] is None and only_static["DA_nn"] is None and only_static["ghost_map_points"] == 0
    only_dynamic = score(np.zeros((1, 3)), [(np.zeros((2, 3)), np.ones(2, bool))])
    assert only_dynamic["SA"] is None and only_dynamic["DA"] == 0.0 and only_dynamic["HA"] is None
    assert only_dynamic["ghost_map_points"] == 1 and only_dynamic["DA_nn"] == 50.0  # two points, one credited
    empty_map = score(np.zeros((0, 3)), [(np.eye(3), np.array([True, False, False]))])
    assert empty_map["DA"] == 100.0 and empty_map["SA"] == 0.0 and empty_map["HA"] == 0.0
    assert empty_map["DA_nn"] == 100.0 and empty_map["ghost_map_points"] == 0


def test_no_add_after_the_second_pass() -> None:
    s = MapScorer(np.zeros((1, 3)))
    s.add(np.zeros((1, 3)), np.ones(1, bool))
    assert s.needs_second_pass
    s.add_static(np.zeros((0, 3)))
    with pytest.raises(RuntimeError, match="second pass"):
        s.add(np.zeros((1, 3)), np.ones(1, bool))


def test_range_window_mask_equals_the_numpy_form() -> None:
    from sgmos_tools.mapping.range_window import range_window_mask

    rng = np.random.default_rng(4)
    pts = (rng.normal(size=(5000, 4)) * [20, 20, 2, 1]).astype(np.float32)
    pts[::97, 1] = np.nan
    pts[::89, 3] = np.inf  # a non-finite intensity drops the point too
    pts[::83, :3] = 0.0
    pts[1] = [3.0, 4.0, 0.0, 0.0]  # range exactly 5: inside (lo, hi] only at the top
    for lo, hi in ((0.0, np.inf), (2.5, 5.0), (5.0, 30.0)):
        xyz = pts[:, :3].astype(np.float64)
        r = np.linalg.norm(xyz, axis=1)
        want = np.isfinite(pts).all(axis=1) & (r > lo) & (r <= hi) & (r > 0)
        np.testing.assert_array_equal(range_window_mask(pts, lo, hi), want)
        assert 100 < want.sum() < want.size
