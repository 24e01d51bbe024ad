"""Deskewing against an independent reference: the matrix exponential of the twist as a power series."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.geometry.deskew import deskew, se3_exp, se3_log, twist_between


def expm(M: np.ndarray) -> np.ndarray:
    """sum M^k / k! (scaled and squared): a reference that shares nothing with the closed form."""
    k = 6
    A = M / 2**k
    out, term = np.eye(4), np.eye(4)
    for n in range(1, 25):
        term = term @ A / n
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


def _twist_matrix(xi: np.ndarray) -> np.ndarray:
    rho, w = xi[:3], xi[3:]
    M = np.zeros((4, 4))
    M[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    M[:3, 3] = rho
    return M


@pytest.mark.parametrize("xi", [np.array([4.0, 0.3, 0.0, 0.02, -0.01, 0.6]), np.array([1e-3, 0, 0, 0, 0, 1e-9])])
def test_exp_log_match_matrix_exponential(xi):
    assert np.allclose(se3_exp(xi), expm(_twist_matrix(xi)), atol=1e-12)
    assert np.allclose(se3_log(expm(_twist_matrix(xi))), xi, atol=1e-10)


def test_deskew_recovers_the_scene_in_the_reference_frame():
    """A static scene seen by a sensor moving at 4 m/s and turning 0.6 rad/s; 0.1 s scan, times around 0."""
    rng = np.random.default_rng(0)
    xi = np.array([4.0, 0.2, 0.05, 0.01, -0.02, 0.6])
    scene = rng.uniform(-40, 40, (5000, 3))  # in the sensor frame at t = 0
    t = rng.uniform(-0.05, 0.05, 5000)
    seen = np.empty_like(scene)
    for i in range(scene.shape[0]):  # p_t = exp(t xi)^-1 p_0
        T = expm(_twist_matrix(xi) * t[i])
        seen[i] = np.linalg.solve(T, np.append(scene[i], 1.0))[:3]
    pts = np.concatenate([seen, np.full((5000, 1), 0.3)], axis=1)
    skew = np.linalg.norm(seen - scene, axis=1).max()
    assert skew > 0.15  # the skew is real: up to 0.2 m + rotation
    out = deskew(pts, t, xi)
    assert np.abs(out[:, :3] - scene).max() < 1e-9
    assert np.all(out[:, 3] == 0.3)
    # another reference instant: the frame at t = +0.05 s
    ref = deskew(pts, t, xi, reference=0.05)
    expect = np.array([np.linalg.solve(expm(_twist_matrix(xi) * 0.05), np.append(p, 1.0))[:3] for p in scene])
    assert np.abs(ref[:, :3] - expect).max() < 1e-9


def test_twist_between_poses_and_unusable_times():
    xi = np.array([2.0, 0.0, 0.1, 0.0, 0.01, -0.3])
    A = expm(_twist_matrix(np.array([1.0, 2.0, 0.0, 0.0, 0.0, 0.4])))
    B = A @ expm(_twist_matrix(xi * 0.1))
    assert np.allclose(twist_between(A, B, 0.1), xi, atol=1e-10)
    pts = np.ones((3, 4), dtype=np.float32)
    assert np.array_equal(deskew(pts, None, xi), pts)
    out = deskew(pts, np.array([np.nan, np.inf, 0.0]), xi)
    assert np.array_equal(out, pts)  # non-finite times: left in place, never an abort


class _MovingSource:
    """A scan source double: a static scene seen while moving at constant twist, with per-point times."""

    kind = "test"
    has_labels = False
    points_ref = None

    def __init__(self, path, xi, n_scans=3, period=0.1):
        rng = np.random.default_rng(1)
        self.path = path
        self.xi, self.period, self.n = xi, period, n_scans
        self.world = np.concatenate([rng.uniform(-30, 30, (3000, 3)), np.ones((3000, 1))], axis=1)  # frame of scan 0
        self.poses = np.stack([expm(_twist_matrix(xi) * k * period) for k in range(n_scans)])

    def __len__(self):
        return self.n

    def truth(self, k):
        """Scene points in the sensor frame at scan k's stamp."""
        return (np.linalg.inv(self.poses[k]) @ self.world.T).T[:, :3]

    def __iter__(self):
        from sgmos_tools.io.source import Scan

        rng = np.random.default_rng(2)
        for k in range(self.n):
            t = rng.uniform(-0.5, 0.5, self.world.shape[0]) * self.period
            pts = np.empty((t.size, 4), dtype=np.float32)
            for i in range(t.size):  # the frame at stamp + t sees p_t = exp(t xi)^-1 p_stamp
                pts[i, :3] = np.linalg.solve(expm(_twist_matrix(self.xi) * t[i]), np.append(self.truth(k)[i], 1))[:3]
            pts[:, 3] = 0.5
            yield Scan(f"{k:06d}", pts, k * self.period, point_times=t)

    def dataset_poses(self):
        return self.poses

    def describe(self):
        return {"kind": "test"}


def test_preprocess_deskews_with_dataset_poses_and_keeps_raw_points(tmp_path):
    from sgmos_tools.pipelines.preprocess import preprocess_source
    from sgmos_tools.sensors import get_sensor

    xi = np.array([4.0, 0.1, 0.0, 0.0, 0.0, 0.5])  # 4 m/s forward, turning 0.5 rad/s
    src = _MovingSource(tmp_path / "src", xi)
    sensor = get_sensor("vlp32c-beams")
    res = preprocess_source(src, tmp_path / "store", sensor, poses="dataset", report_drift=False, workers=1)
    store = res.store
    assert store.manifest["deskew"]["scans"] == 3
    raw = list(src)
    for k in range(3):
        got = store.points(k)[:, :3].astype(np.float64)
        err = np.linalg.norm(got - src.truth(k), axis=1)
        before = np.linalg.norm(raw[k].points[:, :3] - src.truth(k), axis=1)
        assert before.max() > 0.1 and err.max() < 2e-3  # float32 storage; poses are the exact motion
        assert np.array_equal(store.raw_points(k), raw[k].points)
    off = preprocess_source(src, tmp_path / "off", sensor, poses="dataset", report_drift=False, deskew="off")
    assert "deskew" not in off.store.manifest
    assert np.array_equal(off.store.points(1), raw[1].points)


class _SimSource:
    """Rolling-shutter scans of the simulated town (per-point times relative to each stamp), or the same
    scans without their times."""

    kind = "test"
    has_labels = False
    points_ref = None

    def __init__(self, path, frames, *, times=True):
        self.path, self.frames, self.times = path, frames, times

    def __len__(self):
        return len(self.frames)

    def __iter__(self):
        from sgmos_tools.io.source import Scan

        for i, f in enumerate(self.frames):
            yield Scan(f"{i:06d}", f.points, f.stamp, point_times=f.point_times if self.times else None)

    def dataset_poses(self):
        return None

    def describe(self):
        return {"kind": "test", "times": self.times}


def _skew_free(scene, f, reference):
    """Every point of frame ``f`` in the sensor frame at ``f.stamp + reference``: the scene's own ego poses at each
    firing instant (what a global-shutter sensor at that instant would report for the same surface points)."""
    Ts = scene.ego_pose(f.stamp + f.point_times)
    ref = np.linalg.inv(scene.ego_pose(np.array([f.stamp + reference]))[0])
    p = np.concatenate([f.points[:, :3].astype(np.float64), np.ones((f.points.shape[0], 1))], axis=1)
    return (ref @ np.einsum("nij,nj->ni", Ts, p).T).T[:, :3]


def test_kiss_icp_poses_deskew_the_stored_scans(tmp_path):
    """--poses kiss-icp with per-point times: each stored scan deskewed with KISS-ICP's constant-velocity motion
    into the frame of its last firing (KISS-ICP's pose of the scan), raw points kept; without times, untouched.

    Measured (os1-64-beams, seed 3, 8 scans, noise off, ~7 m/s): mean distance to the skew-free points 0.31 m
    raw, 0.066 m deskewed (ratio 0.21; per scan 0.03-0.36 while KISS-ICP's velocity settles over the first scans).
    """
    from sgmos_tools.pipelines.preprocess import preprocess_source
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.sim import Simulator, build_scene
    from sgmos_tools.sim.lidar import Noise

    scene = build_scene(3, duration=0.8)
    frames = [Simulator(scene, "os1-64-beams", noise=Noise.off()).render_frame(i) for i in range(8)]
    sensor = get_sensor("os1-64-beams")
    res = preprocess_source(_SimSource(tmp_path / "s", frames), tmp_path / "store", sensor, poses="kiss-icp", workers=1)
    store = res.store
    assert store.manifest["deskew"]["scans"] == 8 and "KISS-ICP" in store.manifest["deskew"]["method"]
    raw_err, err, ratios = [], [], []
    for i, f in enumerate(frames):
        truth = _skew_free(scene, f, float(f.point_times.max()))
        raw_err.append(np.linalg.norm(f.points[:, :3] - truth, axis=1).mean())
        err.append(np.linalg.norm(store.points(i)[:, :3] - truth, axis=1).mean())
        ratios.append(err[-1] / raw_err[-1])
        assert np.array_equal(store.raw_points(i), f.points)
    assert np.mean(raw_err) > 0.2  # the skew is real
    assert np.mean(err) / np.mean(raw_err) < 0.3 and max(ratios) < 0.5, (raw_err, err)
    plain = preprocess_source(
        _SimSource(tmp_path / "s", frames, times=False), tmp_path / "plain", sensor, poses="kiss-icp", workers=1
    )
    assert plain.store.manifest["deskew"]["scans"] == 0
    for i, f in enumerate(frames):
        assert np.array_equal(plain.store.points(i), f.points)
