"""build-map --attributes (scans_seen, moving_share per map point) and the class-coloured --dynamic-out cloud,
against a brute-force count written here: every scan's world points binned into fixed-origin voxels with numpy,
one vote per scan and voxel (moving when at least half of that scan's points there are labelled moving)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from map_fixtures import MOVING_CAR, make_store

from sgmos_tools.mapping.cloud_io import read_fields
from sgmos_tools.pipelines.build_map import build_map


def brute_votes(store, v: float) -> dict[tuple[int, int, int], list[float]]:
    """voxel (i, j, k) -> [scans that saw it, scans whose points there were mostly moving, sum x, y, z, points]."""
    out: dict[tuple[int, int, int], list[float]] = {}
    for i in range(len(store)):
        pts = store.points(i)[:, :3].astype(np.float64)
        world = pts @ store.pose(i)[:3, :3].T + store.pose(i)[:3, 3]
        moving = ((store.labels(i) & 0xFFFF) >= 251) & ((store.labels(i) & 0xFFFF) <= 259)
        ijk = np.floor(world / v).astype(np.int64)
        keys, inv = np.unique(ijk, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        n_all = np.bincount(inv, minlength=len(keys))
        n_mov = np.bincount(inv, weights=moving, minlength=len(keys))
        sums = np.stack([np.bincount(inv, weights=world[:, c], minlength=len(keys)) for c in range(3)], axis=1)
        for key, a, m, sm in zip(map(tuple, keys), n_all, n_mov, sums, strict=True):
            c = out.setdefault(key, [0, 0, 0.0, 0.0, 0.0, 0])
            c[0] += 1
            c[1] += int(2 * m >= a)
            c[2:5] = [c[2] + sm[0], c[3] + sm[1], c[4] + sm[2]]
            c[5] += a
    return out


def match(positions: np.ndarray, ref: dict, select) -> list[tuple[int, int, int]]:
    """The reference voxel of each map point: the selected one whose mean of all points is nearest."""
    keys = [k for k, c in ref.items() if select(c)]
    means = np.array([[ref[k][2] / ref[k][5], ref[k][3] / ref[k][5], ref[k][4] / ref[k][5]] for k in keys])
    out = []
    for chunk in np.array_split(positions.astype(np.float64), max(1, len(positions) // 256)):
        d2 = ((chunk[:, None, :] - means[None, :, :]) ** 2).sum(-1)
        best = d2.argmin(1)
        assert d2[np.arange(len(chunk)), best].max() < 1e-8  # float32 rounding of the written means only
        out += [keys[j] for j in best]
    return out


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory):
    return make_store(tmp_path_factory.mktemp("attr") / "store", n_scans=6)


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_voxel_map_attributes_match_a_brute_force_count(store, tmp_path: Path, suffix: str) -> None:
    v = 0.5
    out = tmp_path / f"map{suffix}"
    build_map(store, out, labels="ground-truth", voxel=v, vote=0.5, attributes=True)
    f = read_fields(out)
    ref = brute_votes(store, v)
    kept = lambda c: (c[0] - c[1]) > 0.5 * c[0]  # noqa: E731 - the vote rule, static sightings > 0.5 of all
    keys = match(f["positions"], ref, kept)
    seen = np.array([ref[k][0] for k in keys])
    share = np.array([ref[k][1] / ref[k][0] for k in keys])
    np.testing.assert_array_equal(f["scans_seen"], seen)
    np.testing.assert_allclose(f["moving_share"], share, atol=1e-7)
    assert seen.max() > 1 and (share < 0.5).all()  # the vote kept exactly the voxels seen static in most scans
    assert sum(1 for c in ref.values() if kept(c)) == len(keys) == len(set(keys))


def test_raw_map_attributes_come_from_the_vote_voxel(store, tmp_path: Path) -> None:
    out = tmp_path / "raw.ply"
    build_map(store, out, labels="ground-truth", voxel=0, vote_voxel=0.35, attributes=True)
    f = read_fields(out)
    ref = brute_votes(store, 0.35)
    ijk = np.floor(f["positions"].astype(np.float64) / 0.35).astype(np.int64)
    inside = np.all((f["positions"] - ijk * 0.35 > 1e-4) & ((ijk + 1) * 0.35 - f["positions"] > 1e-4), axis=1)
    keys = [tuple(k) for k in ijk[inside]]  # points clear of a voxel face (float32 rounding cannot move them)
    assert inside.mean() > 0.3  # the ground (z = 0) lies on a voxel face: left out
    np.testing.assert_array_equal(f["scans_seen"][inside], [ref[k][0] for k in keys])
    np.testing.assert_allclose(f["moving_share"][inside], [ref[k][1] / ref[k][0] for k in keys], atol=1e-7)
    # a raw map keeps every static-labelled point, so some sit in voxels that moving points shared
    assert f["positions"].shape[0] == sum(
        int((((store.labels(i) & 0xFFFF) < 251) | ((store.labels(i) & 0xFFFF) > 259)).sum()) for i in range(len(store))
    )


def test_dynamic_out_is_coloured_by_class(store, tmp_path: Path) -> None:
    build_map(store, tmp_path / "m.ply", labels="ground-truth", voxel=0, dynamic_out=tmp_path / "gone.ply")
    f = read_fields(tmp_path / "gone.ply")
    # semantic-kitti.yaml colours moving-car (252) [245, 150, 100] in BGR
    assert MOVING_CAR == 252 and (f["colors"] == [100, 150, 245]).all() and f["colors"].shape[0] > 0
    # plain 9 / 251 predictions: removed points red
    preds = tmp_path / "preds"
    preds.mkdir()
    for i, name in enumerate(store.names):
        raw = np.where((store.labels(i) & 0xFFFF) == MOVING_CAR, 251, 9).astype("<u4")
        raw.tofile(preds / f"{name}.label")
    build_map(store, tmp_path / "p.ply", labels=preds, voxel=0.2, dynamic_out=tmp_path / "gone2.pcd")
    g = read_fields(tmp_path / "gone2.pcd")
    assert g["colors"].shape[0] > 0 and (g["colors"] == [230, 25, 30]).all()
