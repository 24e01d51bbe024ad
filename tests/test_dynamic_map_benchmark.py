"""The KTH DynamicMap_Benchmark format: a scene (pcd/*.pcd in the world frame with the sensor pose in VIEWPOINT,
gt_cloud.pcd with intensity 1 dynamic / 0 static) goes through `run`, and `evaluate-map --gt-cloud` scores the map
by the benchmark's rule (export_eval_pcd.cpp + evaluate_all.py); scores are checked against hand computations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from map_fixtures import MOVING_CAR, pose_at, world_scan
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.io.dynamic_map import DynamicMapScene
from sgmos_tools.pipelines.evaluate_map import evaluate_gt_cloud

N_SCANS = 8


def quaternion_wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a rotation about z only (the fixture's poses): written here, not taken from the library."""
    yaw = math.atan2(R[1, 0], R[0, 0])
    return math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)


def write_pcd_by_hand(path: Path, xyz: np.ndarray, intensity: np.ndarray, pose: np.ndarray) -> None:
    """A PCL-style binary PointXYZI PCD, header typed out as the benchmark's docs show it."""
    w, x, y, z = quaternion_wxyz(pose[:3, :3])
    t = [float(v) for v in pose[:3, 3]]
    n = xyz.shape[0]
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\n"
        f"TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
        f"VIEWPOINT {t[0]!r} {t[1]!r} {t[2]!r} {w!r} {x!r} {y!r} {z!r}\nPOINTS {n}\nDATA binary\n"
    )
    body = np.column_stack([xyz, intensity]).astype("<f4").tobytes()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(header.encode() + body)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight scans of the map fixtures' street (ground, wall, parked car, a car driving past) in the format."""
    root = tmp_path_factory.mktemp("dmb") / "scene"
    gt_xyz, gt_lab = [], []
    for t in range(N_SCANS):
        world, labels = world_scan(t)
        write_pcd_by_hand(root / "pcd" / f"{t:06d}.pcd", world[:, :3], world[:, 3], pose_at(t))
        gt_xyz.append(world[:, :3])
        gt_lab.append((labels == MOVING_CAR).astype(np.float32))
    write_pcd_by_hand(root / "gt_cloud.pcd", np.concatenate(gt_xyz), np.concatenate(gt_lab), np.eye(4))
    return root


def test_scene_source_gives_sensor_frame_points_and_viewpoint_poses(scene: Path) -> None:
    src = DynamicMapScene(scene)
    assert len(src) == N_SCANS and src.names[0] == "000000"
    poses = src.dataset_poses()
    for t, s in enumerate(src):
        np.testing.assert_allclose(poses[t], pose_at(t), atol=1e-12)
        world, _ = world_scan(t)
        back = s.points[:, :3].astype(np.float64) @ pose_at(t)[:3, :3].T + pose_at(t)[:3, 3]
        np.testing.assert_allclose(back, world[:, :3].astype(np.float32), atol=2e-5)  # float32 round trips
        np.testing.assert_array_equal(s.points[:, 3], world[:, 3].astype(np.float32))


def test_benchmark_rule_on_a_hand_made_case(tmp_path: Path) -> None:
    """Four static and two dynamic GT points; the map keeps two static (one 4.9 cm off), misses two (one 5.1 cm
    off) and keeps one dynamic point (a ghost): by hand SA = 2/4 and DA = 1/2."""
    gt = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [10, 0, 0], [11, 0, 0]], dtype=np.float64)
    label = np.array([0, 0, 0, 0, 1, 1], dtype=np.float32)
    write_pcd_by_hand(tmp_path / "gt_cloud.pcd", gt, label, np.eye(4))
    # map: exactly at GT 0, 4.9 cm from GT 1, 5.1 cm from GT 2 (removed), nothing near GT 3, a ghost on GT 4
    kept = np.array([[0, 0, 0], [1.049, 0, 0], [2, 0.051, 0], [10, 0, 0.01]], dtype=np.float64)
    write_pcd_by_hand(tmp_path / "out.pcd", kept, np.zeros(4), np.eye(4))
    r = evaluate_gt_cloud(tmp_path / "out.pcd", tmp_path / "gt_cloud.pcd", export_gt=tmp_path / "eval" / "x.pcd")
    # static: GT 0, 1 kept; GT 2, 3 removed -> SA 2/4. dynamic: GT 4 kept (ghost), GT 5 removed -> DA 1/2
    assert (r["SA"], r["DA"]) == (50.0, 50.0)
    assert r["AA"] == pytest.approx(50.0) and r["HA"] == pytest.approx(50.0)
    assert (r["static_points"], r["dynamic_points"], r["exported_static"], r["exported_dynamic"]) == (4, 2, 3, 3)
    import open3d as o3d  # the exported GT read by another library: intensity 0 kept, 1 removed

    pc = o3d.t.io.read_point_cloud(str(tmp_path / "eval" / "x.pcd"))
    np.testing.assert_array_equal(pc.point.intensity.numpy().reshape(-1), [0, 0, 1, 1, 0, 1])
    np.testing.assert_array_equal(pc.point.positions.numpy(), gt.astype(np.float32))


@pytest.mark.slow
def test_run_then_evaluate_map_gt_cloud_equals_a_hand_computation(scene: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", str(scene), "--out", str(out), "--sensor", "vlp16", "--voxel", "0", "-q"])
    assert res.exit_code == 0, res.output
    manifest = json.loads((out / "store" / "manifest.json").read_text())
    assert manifest["params"]["source"]["kind"] == "dynamic-map" and manifest["poses_source"] == "dataset"
    # the geometric labels `run` made, and (to exercise DA) labels from the scene's own moving car
    truth = tmp_path / "truth"
    truth.mkdir()
    for t in range(N_SCANS):
        _, labels = world_scan(t)
        np.where(labels == MOVING_CAR, 251, 9).astype("<u4").tofile(truth / f"{t:06d}.label")
    for name, labels in (("sgmos", "predictions"), ("truth", str(truth))):
        bench = scene / f"{name}_output.pcd"
        args = [
            "build-map",
            str(out / "store"),
            "--drop-moving",
            "--voxel",
            "0",
            "--labels",
            labels,
            "--out",
            str(bench),
        ]
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
        res = runner.invoke(app, ["evaluate-map", str(bench), "--gt-cloud", str(scene / "gt_cloud.pcd"), "--json"])
        assert res.exit_code == 0, res.output
        got = json.loads(res.stdout)
        sa, da = hand_scores(bench, scene / "gt_cloud.pcd")
        assert got["SA"] == pytest.approx(sa, abs=1e-9) and got["DA"] == pytest.approx(da, abs=1e-9)
        assert got["AA"] == pytest.approx(math.sqrt(sa * da))
        assert sa > 95  # static structure kept
        if name == "truth":
            assert da > 90 and got["HA"] == pytest.approx(2 * sa * da / (sa + da))


def hand_scores(map_path: Path, gt_path: Path) -> tuple[float, float]:
    """Each GT point's distance to its nearest map point (numpy, in chunks; clouds read by Open3D), counted as
    export_eval_pcd.cpp and evaluate_all.py count: removed iff farther than 0.05 m."""
    import open3d as o3d

    map_xyz = o3d.t.io.read_point_cloud(str(map_path)).point.positions.numpy().astype(np.float64)
    gt = o3d.t.io.read_point_cloud(str(gt_path))
    gt_xyz = gt.point.positions.numpy().astype(np.float64)
    dyn = gt.point.intensity.numpy().reshape(-1) == 1
    removed = np.ones(gt_xyz.shape[0], bool)
    for s in range(0, gt_xyz.shape[0], 512):
        if map_xyz.shape[0]:
            d2 = ((gt_xyz[s : s + 512, None, :] - map_xyz[None, :, :]) ** 2).sum(-1).min(1)
            removed[s : s + 512] = np.sqrt(d2) > 0.05
    sa = 100 * np.count_nonzero(~removed & ~dyn) / np.count_nonzero(~dyn)
    da = 100 * np.count_nonzero(removed & dyn) / np.count_nonzero(dyn)
    return sa, da


def test_evaluate_map_needs_exactly_one_ground_truth(scene: Path) -> None:
    res = CliRunner().invoke(app, ["evaluate-map", str(scene / "gt_cloud.pcd")])
    assert res.exit_code == 2 and "exactly one of --gt" in res.output
