"""A deskewed query read as fired (``firing_poses``): each column's firing pose recovered from the points, the
one-pass counts equal to the per-pair states, and stores that were never deskewed left exactly as before."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sgmos_tools.detect import GeometricDetector, GeometricParams
from sgmos_tools.detect.firing import column_frames
from sgmos_tools.detect.visibility import classify
from sgmos_tools.geometry.deskew import se3_exp
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.sensors import get_sensor

ON = GeometricParams(firing_poses=True)


def _rotation_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_column_frames_recover_each_columns_rigid_motion() -> None:
    # each column's points moved by its own known rigid transform (written here as rotation + translation, not
    # with the module's maths); column 5 holds two points only and takes its nearest column's pose
    rng = np.random.default_rng(4)
    W = 12
    fired, deskewed, col, truth = [], [], [], []
    for c in range(W):
        R = _rotation_z(0.002 * c) @ _rotation_x(-0.001 * c)
        t = np.array([0.05 * c, -0.01 * c, 0.002 * c])
        n = 2 if c == 5 else 40
        p = rng.uniform(-20.0, 20.0, (n, 3))
        fired.append(p)
        deskewed.append(p @ R.T + t)
        col.append(np.full(n, c))
        inv = np.eye(4)
        inv[:3, :3], inv[:3, 3] = R.T, -R.T @ t
        truth.append(inv)
    fired_a, desk_a, col_a = np.concatenate(fired), np.concatenate(deskewed), np.concatenate(col)
    col_a[:3] = -1  # points off the image carry no column
    frames = column_frames(fired_a, desk_a, col_a, W)
    assert frames.shape == (W, 4, 4)
    for c in range(W):
        if c != 5:
            np.testing.assert_allclose(frames[c], truth[c], atol=1e-9)
    assert np.allclose(frames[5], truth[4]) or np.allclose(frames[5], truth[6])
    # no column with enough points: identities
    np.testing.assert_array_equal(column_frames(fired_a[:2], desk_a[:2], np.array([0, 1]), 4)[2], np.eye(4))


def test_a_rolling_query_whose_columns_share_one_pose_is_the_plain_test() -> None:
    sensor = get_sensor("hdl64-512")
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-30.0, 30.0, (3000, 3))
    xyz[:, 2] = rng.uniform(-2.0, 1.0, 3000)
    normals = np.full(xyz.shape, np.nan, dtype=np.float32)
    active = np.ones(len(xyz), dtype=bool)
    image = rng.uniform(3.0, 60.0, (sensor.H, sensor.W)).astype(np.float32)
    T = se3_exp(np.array([0.4, -0.1, 0.02, 0.001, -0.002, 0.01]))
    kw = dict(half_rows=1, half_cols=1, tau0=0.2, tau_rel=0.01, beam_scale=1.0, max_incidence=89.0,
              default_incidence=60.0, ego_range=2.5, max_view_change=10.0, lateral_margin=0.2)  # fmt: skip
    plain = classify(xyz, normals, active, T, image, sensor, **kw)
    shared = classify(xyz, normals, active, T, image, sensor, np.broadcast_to(T, (sensor.W, 4, 4)), **kw)
    np.testing.assert_array_equal(shared, plain)
    assert (plain == 1).sum() > 100 and (plain == 2).sum() > 10
    moved = np.broadcast_to(se3_exp(np.array([1.0, 0, 0, 0, 0, 0])) @ T, (sensor.W, 4, 4))
    assert not np.array_equal(classify(xyz, normals, active, T, image, sensor, moved, **kw), plain)


@pytest.fixture(scope="module")
def rolling_store(tmp_path_factory: pytest.TempPathFactory):
    """Six OS1-64-table scans fired with rolling shutter, deskewed with the log's exact poses."""
    from sgmos_tools.sim.writer import write_sequence

    root = tmp_path_factory.mktemp("rolling")
    write_sequence(root / "sim", frames=6, sensor="os1-64-beams", seed=5, sweep_motion=True, fmt="mcap")
    sensor = get_sensor("os1-64-beams").with_projection("uniform").with_resolution(W=512)
    (res,) = preprocess_input(root / "sim" / "sim.mcap", root / "store", sensor=sensor, poses_topic="/pose",
                              workers=1, force=True)  # fmt: skip
    return res.store


def test_rolling_queries_counted_in_one_pass_equal_the_per_pair_states(rolling_store) -> None:
    det = GeometricDetector(rolling_store, ON)
    assert all(rolling_store.is_deskewed(i) for i in range(len(rolling_store)))
    t = 2
    xyz, _, _, _, _, active, _, normals = det._scan_inputs(t)
    offsets, states = det.states(t, xyz, normals, active)
    ref_free, ref_hit = det.states_counts(offsets, states)
    fast_free, fast_hit = det.counts(t, xyz, normals, active)
    np.testing.assert_array_equal(fast_free, ref_free)
    np.testing.assert_array_equal(fast_hit, ref_hit)
    # and the firing poses reach the test: the stored (deskewed) images give other answers
    off_free, off_hit = GeometricDetector(rolling_store).counts(t, xyz, normals, active)
    assert not (np.array_equal(off_free, fast_free) and np.array_equal(off_hit, fast_hit))


def test_firing_poses_leave_a_store_that_was_not_deskewed_as_it_was(tmp_path: Path) -> None:
    from geometric_fixtures import sim_sequence

    seq = sim_sequence(tmp_path / "sim", seed=3, frames=5)
    (res,) = preprocess_input(seq, tmp_path / "store", sensor="hdl64-512", poses="dataset")
    store = res.store
    det_on = GeometricDetector(store, ON)
    assert det_on.firing(2) is None and not store.is_deskewed(2)
    a, b = det_on.detect(2), GeometricDetector(store, dataclasses.replace(ON, firing_poses=False)).detect(2)
    np.testing.assert_array_equal(a.mos, b.mos)
    np.testing.assert_array_equal(a.n_free, b.n_free)
    np.testing.assert_array_equal(a.n_hit, b.n_hit)
