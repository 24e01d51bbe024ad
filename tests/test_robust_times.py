"""Point times a real log contains: never handed to KISS-ICP in a form that aborts it (issue 11, item 1)."""

from __future__ import annotations

import json

import numpy as np
from robust_fixtures import SENSOR, cli, constant_time_log

from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.store import open_store


def test_constant_time_field_runs_to_a_full_store_labels_and_map_with_one_warning(tmp_path):
    """The issue's SIGABRT: a PointCloud2 `time` field present but all zero (drivers that leave it unset)."""
    log = constant_time_log(tmp_path / "drive.mcap", n=12)
    out = tmp_path / "runs" / "d"
    r = cli("run", log, "--out", out, "--sensor", SENSOR, "--json", "--quiet")
    assert r.signal is None, r.err[-2000:]
    assert r.rc == 0, r.err[-2000:]
    rep = json.loads(r.out)
    (seq,) = rep["sequences"]
    store = open_store(out / "store")
    assert len(store) == seq["scans"] == 12 and store.manifest["poses_source"] == "kiss-icp"
    assert np.isfinite(store.poses).all()
    assert all((store.predictions_dir / f"{n}.label").is_file() for n in store.names)
    xyz, _ = read_cloud(out / "map.ply")
    assert xyz.shape[0] == seq["map_points"] > 100
    time_warnings = [w for w in rep["warnings"] if "point times" in w]
    assert len(time_warnings) == 1, rep["warnings"]
    assert "constant point times in 12" in time_warnings[0] and "deskewing off for 12 of 12" in time_warnings[0]
    # no stored times for scans whose times were dropped
    assert store.point_times(0) is None


# --- the sanitiser on each kind of time a driver sends (library layer; the truth is built, not computed) ---

from sgmos_tools.ingest.odometry import KissOdometry  # noqa: E402
from sgmos_tools.ingest.point_times import MAX_SWEEP_S, deskew_fractions, sanitize_point_times  # noqa: E402
from sgmos_tools.sensors import get_sensor  # noqa: E402

SWEEP = np.linspace(0.0, 0.0999, 1000)  # one 10 Hz sweep in firing order, seconds from the first firing


def test_times_relative_to_the_stamp_are_shifted_to_the_first_firing():
    for offset in (0.0, -0.05, 3.0):  # centred on the stamp (the simulator), negative, late stamp
        t, problem = sanitize_point_times(SWEEP + offset, SWEEP.size)
        assert problem is None
        np.testing.assert_allclose(t, SWEEP, atol=1e-12)


def test_absolute_unix_seconds_become_seconds_from_the_first_firing():
    t, problem = sanitize_point_times(1_700_000_000.25 + SWEEP, SWEEP.size)
    assert problem is None
    np.testing.assert_allclose(t, SWEEP, atol=1e-6)  # float64 holds a UNIX time to ~0.2 us


def test_unix_nanoseconds_in_a_float_field_are_read_as_nanoseconds():
    ns = 1_700_000_000_250_000_000.0 + SWEEP * 1e9
    t, problem = sanitize_point_times(ns, SWEEP.size)
    assert problem is not None and "nanosecond" in problem
    np.testing.assert_allclose(t, SWEEP, atol=1e-6)


def test_constant_nan_inf_and_length_mismatch_are_dropped_with_the_reason():
    for bad, why in [
        (np.zeros(1000), "constant"),
        (np.where(np.arange(1000) == 7, np.nan, SWEEP), "non-finite"),
        (np.where(np.arange(1000) == 7, np.inf, SWEEP), "non-finite"),
        (SWEEP[:999], "999 point times for 1000 points"),
    ]:
        t, problem = sanitize_point_times(bad, 1000)
        assert t is None and why in problem


def test_a_span_longer_than_a_sweep_is_dropped():
    t, problem = sanitize_point_times(SWEEP * 10.0, SWEEP.size)  # 1 s: ten sweeps
    assert t is None and "longer than a sweep" in problem
    t, problem = sanitize_point_times(SWEEP * 2.0, SWEEP.size)  # 0.2 s: one 5 Hz sweep is fine
    assert problem is None and t.max() < MAX_SWEEP_S


def test_a_sweep_wrapped_at_the_boundary_is_unwrapped():
    """Ouster t across the sweep boundary: the second half of the columns was fired one sweep later."""
    fired = np.arange(1000) * 1e-4  # true firing times
    wrapped = np.concatenate([fired[500:], fired[:500]])  # columns 500.. of frame k, then 0..499 of frame k+1
    t_true = np.concatenate([fired[500:], fired[:500] + 0.1]) - fired[500]
    t, problem = sanitize_point_times(wrapped, 1000)
    assert problem is not None and "wrapped" in problem
    np.testing.assert_allclose(t, t_true, atol=1e-9)


def test_rows_that_each_restart_are_not_a_wrap():
    """An organised cloud row by row: every row is one sweep in column order (many restarts, no repair)."""
    rows = np.tile(SWEEP[:100], 8)
    t, problem = sanitize_point_times(rows, rows.size)
    assert problem is None
    np.testing.assert_allclose(t, rows, atol=1e-12)


def test_deskew_fractions_never_have_a_zero_span():
    assert deskew_fractions(None).size == 0
    assert deskew_fractions(np.zeros(5)).size == 0
    assert deskew_fractions(np.array([0.3])).size == 0
    np.testing.assert_allclose(deskew_fractions(np.array([0.0, 0.05, 0.1])), [0.0, 0.5, 1.0])


def test_register_survives_times_that_abort_kiss_icp_and_carries_empty_scans():
    """Each of these times made kiss-icp 1.3 abort (SIGABRT) or raise when handed on as they were."""
    from robust_fixtures import room_scan

    odom = KissOdometry(get_sensor("vlp16"))
    for i, times in enumerate([np.zeros(5760), np.full(5760, np.nan), None, np.zeros(5760)]):
        pts, _sweep = room_scan(i)
        odom.register(pts, times)
    last_motion = np.linalg.inv(odom.poses[-2]) @ odom.poses[-1]
    carried = odom.register(np.zeros((0, 4), np.float32))  # an empty scan: constant velocity
    np.testing.assert_allclose(np.linalg.inv(odom.poses[-2]) @ carried, last_motion, atol=1e-9)
    assert np.linalg.norm(last_motion[:3, 3]) > 0.1  # the sensor did move (0.3 m a scan)
    assert len(odom.poses) == 5 and np.isfinite(np.asarray(odom.poses)).all()
