"""build_map / evaluate_map end to end on a small synthetic store: ground truth gives a clean map, predictions
give scores, files round-trip through Open3D, the same input gives the same bytes, the safety margins act."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from map_fixtures import BUILDING, make_store, write_noisy_predictions

from sgmos_tools.errors import ConfigError
from sgmos_tools.geometry import transform_points
from sgmos_tools.labels import MOS_MOVING, is_moving_raw, to_mos
from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.pipelines.build_map import build_map, meta_path
from sgmos_tools.pipelines.evaluate_map import evaluate_map
from sgmos_tools.store.predictions import prepare_predictions_dir, write_prediction


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory):
    s = make_store(tmp_path_factory.mktemp("map") / "store", 12)
    write_noisy_predictions(s, s.predictions_dir, miss=0.15, false_alarm=0.01)
    return s


def gt_world(store, frames=None):
    """All ground-truth points in the world frame with intensity and moving flags (brute force)."""
    xyz, inten, mov = [], [], []
    for i in frames or range(len(store)):
        p = store.points(i)
        xyz.append(transform_points(store.pose(i), p[:, :3].astype(np.float64)))
        inten.append(p[:, 3].astype(np.float64))
        mov.append(is_moving_raw(store.labels(i)))
    return np.concatenate(xyz), np.concatenate(inten), np.concatenate(mov)


@pytest.mark.parametrize("voxel", [0.0, 0.02])
def test_ground_truth_labels_leave_no_moving_point(store, tmp_path: Path, voxel: float) -> None:
    out = tmp_path / "map.pcd"
    r = build_map(store, out, labels="ground-truth", voxel=voxel)
    e = evaluate_map(out, store)
    assert e["DA"] == 100.0 and e["ghost_points"] == 0 and e["ghost_map_points"] == 0
    assert e["SA"] == 100.0  # exact: every ground-truth static point is in (or within 5 cm of) the map
    assert e["dynamic_points"] > 0 and e["static_points"] > 5 * e["dynamic_points"]
    assert r.map_points == e["map_points"]
    if voxel == 0:
        assert r.map_points == e["static_points"]


def test_predicted_labels_report_their_scores(store, tmp_path: Path) -> None:
    out = tmp_path / "map.pcd"
    r = build_map(store, out, voxel=0.02)  # default: the store's predictions
    assert r.labels == "predictions"
    e = evaluate_map(out, store)
    # 15 % of the moving points were missed on purpose, 1 % of static points flagged moving. Measured with the
    # fixture's seed 0: DA 81.67, SA 99.344; over prediction seeds 0-3: DA 80.52-81.67, SA 99.317-99.394
    assert e["DA"] == pytest.approx(81.67, abs=1.5)
    assert e["SA"] == pytest.approx(99.34, abs=0.1)
    assert e["AA"] == pytest.approx(math.sqrt(e["SA"] * e["DA"]))
    assert e["ghost_points"] == e["dynamic_kept"] > 0
    assert e["ghost_map_points"] > 0


def test_map_without_drop_moving_keeps_every_ghost(store, tmp_path: Path) -> None:
    out = tmp_path / "all.ply"
    build_map(store, out, voxel=0.0, drop_moving=False)
    e = evaluate_map(out, store)
    assert e["DA"] == 0.0 and e["SA"] == 100.0


@pytest.mark.parametrize("suffix", [".pcd", ".ply"])
def test_file_round_trips_through_open3d_with_voxel_means(store, tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"map{suffix}"
    voxel = 0.25
    build_map(store, out, labels="ground-truth", voxel=voxel)
    xyz, inten, mov = gt_world(store)
    keys, inv = np.unique(np.floor(xyz[~mov] / voxel).astype(np.int64), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = np.bincount(inv)
    ref = np.stack([np.bincount(inv, w) / n for w in (*xyz[~mov].T, inten[~mov])], axis=1)
    pc = o3d.t.io.read_point_cloud(str(out))
    pos = pc.point.positions.numpy()
    got_i = pc.point.intensity.numpy().reshape(-1)
    assert pos.dtype == np.float32 and pos.shape == (len(keys), 3)
    # voxels are written in key order, which is np.unique's lexicographic (i, j, k) order
    np.testing.assert_allclose(pos, ref[:, :3], atol=1e-5)
    np.testing.assert_allclose(got_i, ref[:, 3], atol=1e-6)
    legacy = o3d.io.read_point_cloud(str(out))  # the other Open3D reader (and what CloudCompare-like tools see)
    assert len(legacy.points) == len(keys)
    if suffix == ".pcd":
        head = out.read_bytes()[:200]
        assert b"FIELDS x y z intensity" in head and b"DATA binary" in head


def test_same_input_gives_the_same_bytes(store, tmp_path: Path) -> None:
    files = []
    for k in range(2):
        m, d = tmp_path / f"m{k}.pcd", tmp_path / f"d{k}.pcd"
        build_map(store, m, voxel=0.1, dynamic_out=d, dilate=0.2, vote=0.5)
        files.append((m.read_bytes(), d.read_bytes()))
    assert files[0] == files[1]
    assert len(files[0][0]) > 1000


def test_dynamic_out_holds_what_the_map_lost(store, tmp_path: Path) -> None:
    m, d = tmp_path / "m.pcd", tmp_path / "d.pcd"
    r = build_map(store, m, labels="ground-truth", voxel=0.0, dynamic_out=d)
    xyz, _, mov = gt_world(store)
    kept, _ = read_cloud(m)
    gone, _ = read_cloud(d)
    assert kept.shape[0] + gone.shape[0] == r.points_used == xyz.shape[0]
    assert gone.shape[0] == r.points_moving == mov.sum()
    np.testing.assert_allclose(np.sort(gone[:, 0]), np.sort(xyz[mov, 0].astype(np.float32)), atol=1e-4)


def test_dilate_removes_static_points_next_to_moving_ones(store, tmp_path: Path) -> None:
    base = evaluate_map(_built(store, tmp_path / "a.pcd", voxel=0.0), store)
    out = tmp_path / "b.pcd"
    r = build_map(store, out, voxel=0.0, dilate=0.3)
    dil = evaluate_map(out, store)
    assert r.points_dilated > 0
    assert dil["DA"] > base["DA"] + 5  # missed car points sit next to detected ones
    assert dil["SA"] < base["SA"]  # the price: road points under the car go too


def test_dilate_world_removes_what_other_scans_saw_next_to_a_removed_point() -> None:
    """A point of scan B 3 cm from a point scan A labelled moving goes (a missed part of the mover, or the road
    under its tyre); one 13 cm away stays; in raw mode and between neighbouring voxels alike."""
    from sgmos_tools.mapping.accumulate import MapAccumulator

    a = np.array([[0.09, 0.0, 0.0], [5.0, 0.0, 0.0]])
    b = np.array([[0.12, 0.0, 0.0], [0.22, 0.0, 0.0], [5.0, 1.0, 0.0]])
    for voxel in (0.0, 0.1):
        acc = MapAccumulator(voxel, dilate_world=0.05)
        acc.add(a, np.zeros(2), np.array([True, False]), None)
        acc.add(b, np.zeros(3), np.zeros(3, bool), None)
        c = acc.clouds(removed=True, removed_classes=False)
        kept = {tuple(np.round(p.astype(np.float64), 2).tolist()) for p in c.map_xyz}
        assert (0.12, 0.0, 0.0) not in kept and (0.22, 0.0, 0.0) in kept, (voxel, kept)
        assert {(5.0, 0.0, 0.0), (5.0, 1.0, 0.0)} <= kept and acc.n_dilated_world == 1
        assert c.n_removed == 2
        none = MapAccumulator(voxel)
        none.add(a, np.zeros(2), np.array([True, False]), None)
        none.add(b, np.zeros(3), np.zeros(3, bool), None)
        assert none.clouds(removed=False, removed_classes=False).map_xyz.shape[0] == 4


def test_dilate_world_leaves_no_map_point_near_a_moving_one(store, tmp_path: Path) -> None:
    out = tmp_path / "w.pcd"
    r = build_map(store, out, labels="ground-truth", voxel=0.0, dilate_world=0.5)  # the fixture's gaps: 0.3 m
    base = evaluate_map(_built(store, tmp_path / "g.pcd", labels="ground-truth", voxel=0.0), store)
    wide = evaluate_map(out, store)
    assert r.points_dilated_world > 0 and json.loads(meta_path(out).read_text())["dilate_world"] == 0.5
    assert wide["SA"] < base["SA"] and wide["DA"] >= base["DA"]
    kept, _ = read_cloud(out)
    xyz, _, mov = gt_world(store)
    moving = xyz[mov]
    sample = kept[np.random.default_rng(0).choice(kept.shape[0], 3000, replace=False)].astype(np.float64)
    d2 = ((sample[:, None, :] - moving[None, ::4, :]) ** 2).sum(-1).min(axis=1)  # brute force, every 4th mover
    assert d2.min() > 0.5**2 - 1e-6
    with pytest.raises(ConfigError, match="--dilate-world"):
        build_map(store, tmp_path / "x.pcd", dilate_world=-1.0)


def test_vote_restores_consistency_across_scans(store, tmp_path: Path) -> None:
    base = evaluate_map(_built(store, tmp_path / "a.pcd", voxel=0.0), store)
    voted = evaluate_map(_built(store, tmp_path / "b.pcd", voxel=0.0, vote=0.5, vote_voxel=0.3), store)
    assert voted["DA"] > base["DA"] and voted["SA"] > base["SA"]
    meta = json.loads(meta_path(tmp_path / "b.pcd").read_text())
    assert meta["vote"] == 0.5 and meta["vote_voxel"] == 0.3


def test_movable_only_spares_static_classes(store, tmp_path: Path) -> None:
    """A predictor that calls the whole wall moving: with semantics, --movable-only keeps the wall."""
    pred = tmp_path / "pred"
    prepare_predictions_dir(pred, {"method": "wall-is-moving"})
    n_wall = 0
    for i, name in enumerate(store.names):
        gt = store.labels(i)
        mos = to_mos(gt)
        mos[(gt & 0xFFFF) == BUILDING] = MOS_MOVING
        n_wall += int(((gt & 0xFFFF) == BUILDING).sum())
        write_prediction(pred, name, mos)
    plain = build_map(store, tmp_path / "a.pcd", labels=pred, voxel=0.0)
    spared = build_map(store, tmp_path / "b.pcd", labels=pred, voxel=0.0, movable_only=True, semantics="ground-truth")
    assert spared.points_spared == n_wall and spared.map_points == plain.map_points + n_wall
    ea, eb = evaluate_map(tmp_path / "a.pcd", store), evaluate_map(tmp_path / "b.pcd", store)
    assert eb["SA"] == 100.0 > ea["SA"] and eb["DA"] == ea["DA"] == 100.0
    # labels without semantic classes: nothing can be spared, and the result says so
    no_sem = build_map(store, tmp_path / "c.pcd", labels=pred, voxel=0.0, movable_only=True)
    assert no_sem.points_spared == 0 and no_sem.map_points == plain.map_points
    assert any("semantic" in w for w in no_sem.warnings)


def test_frames_and_range_window_carry_into_evaluation(store, tmp_path: Path) -> None:
    out = tmp_path / "m.pcd"
    r = build_map(store, out, labels="ground-truth", voxel=0.0, frames="3:7", min_range=3.0, max_range=15.0)
    assert r.scans == 4
    e = evaluate_map(out, store)  # frames and ranges come from m.pcd.json
    assert e["frames"] == [3, 7] and e["min_range"] == 3.0 and e["max_range"] == 15.0
    assert e["SA"] == 100.0 and e["DA"] == 100.0
    n = 0
    for i in range(3, 7):
        rng = np.linalg.norm(store.points(i)[:, :3], axis=1)
        n += int(((rng > 3.0) & (rng <= 15.0)).sum())
    assert e["static_points"] + e["dynamic_points"] == n == r.points_used
    whole = evaluate_map(out, store, frames="0:12")  # the scans the map never saw count as lost
    assert whole["SA"] < 60.0


def test_preview_draws_static_by_height_and_removed_in_red(store, tmp_path: Path) -> None:
    from PIL import Image

    png = tmp_path / "p.png"
    build_map(store, tmp_path / "m.pcd", labels="ground-truth", voxel=0.1, preview=png)
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[0] > 100 and img.shape[1] > 100
    red = (img == [230, 30, 30]).all(axis=2)
    assert red.sum() > 50  # the moving car's trail
    colours = {tuple(c) for c in img[~red].reshape(-1, 3)[::7]}
    assert len(colours) > 20  # a height ramp, not one flat colour


def _built(store, out: Path, **kw) -> Path:
    build_map(store, out, **kw)
    return out
