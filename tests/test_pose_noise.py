"""The geometric method holds up under GPS/INS-sized pose error (issue 22: KITTI's poses are cm / 0.1 deg off).

Measured here with the defaults (``sgmos_tools.geometry.pose_noise.KITTI_GPS_INS``: 2 cm / 0.1-0.15 deg drift over
5 s plus 1 cm / 0.05 deg jitter; benchmarks/bench_pose_noise.py gives the larger runs):

- simulated, HDL-64E beam table at 512 columns, seed 21, 12 scans: moving IoU 86.95 % with exact poses and
  86.95 % with the error at 1x and 2x (draw 1): a drop of 0.00 points. Pose refinement absorbs it: with
  ``refine_poses=false`` the same 2x error drops the IoU by 1.65 points (86.82 -> 85.17 %), so the error does reach
  the method and the band below fails if refinement stops absorbing it;
- real KITTI frame 0 (six scans, KITTI's poses): 85 of 88 movers, 10 false positives, the same with the error added
  (draws 1-3 at 1x and 2x).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geometric_fixtures import sim_sequence

from sgmos_tools.detect import GeometricDetector, GeometricParams
from sgmos_tools.evaluation.mos import ConfusionMOS
from sgmos_tools.geometry.pose_noise import KITTI_GPS_INS, perturb_poses
from sgmos_tools.io.kitti import read_label, write_poses
from sgmos_tools.labels import MOS_MOVING, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.pipelines.segment_geometric import segment_geometric
from sgmos_tools.sensors import get_sensor
from sgmos_tools.store import SequenceStore
from sgmos_tools.store.predictions import read_prediction

SEED, FRAMES = 21, 12  # 0 and 3 were used for tuning
IOU_EXACT = 0.9391  # measured 0.939075 (0.869458 with max_incidence 80)
BAND = 0.003  # measured drop 0.0000 (1x) and -0.0000 (2x): refinement gives the same labels back
NO_REFINE_DROP = 0.010  # measured 0.0255 at 2x without refinement (0.0165 with max_incidence 80)


def _store(src: Path, out: Path, sensor: Any, poses: str) -> SequenceStore:
    # force: the simulated sequence declares its sensor at full width (64 x 2080); used here at 512 columns
    (res,) = preprocess_input(src, out, sensor=sensor, poses=poses, workers=1, force=True)
    return res.store


def _noisy(src: Path, exact: SequenceStore, out: Path, sensor: Any, scale: float, seed: int = 1) -> SequenceStore:
    """The same points with the poses perturbed (a LiDAR-frame pose file, as a user would pass it)."""
    pose_file = out.with_name(out.name + "-poses.txt")
    write_poses(pose_file, perturb_poses(exact.poses, KITTI_GPS_INS.scaled(scale), seed=seed, times=exact.times))
    store = _store(src, out, sensor, str(pose_file))
    assert np.abs(store.poses[:, :3, 3] - exact.poses[:, :3, 3]).max() > 0.01 * scale  # the error is really there
    return store


def _iou(store: SequenceStore, out: Path, **geo: Any) -> float:
    segment_geometric(store, out, **geo)
    conf = ConfusionMOS()
    for i, name in enumerate(store.names):
        conf.add(read_prediction(out, name, expected=store.num_points(i)), store.labels(i))
    return float(conf.iou_moving)


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SequenceStore, Any, Path]:
    root = tmp_path_factory.mktemp("pose-noise")
    src = sim_sequence(root / "sim", seed=SEED, frames=FRAMES, sensor="hdl64e-beams")
    sensor = get_sensor("hdl64e-beams").with_projection("uniform").with_resolution(W=512)
    return src, _store(src, root / "exact", sensor, "dataset"), sensor, root


def test_kitti_sized_pose_error_costs_the_default_method_nothing(sim: tuple[Path, SequenceStore, Any, Path]) -> None:
    src, exact, sensor, root = sim
    base = _iou(exact, root / "pred-exact")
    assert base == pytest.approx(IOU_EXACT, abs=0.005)
    for scale in (1.0, 2.0):
        noisy = _iou(_noisy(src, exact, root / f"x{scale:g}", sensor, scale), root / f"pred-x{scale:g}")
        assert abs(base - noisy) <= BAND, f"{scale}x KITTI pose error: IoU {base:.4f} -> {noisy:.4f}"


def test_without_refinement_the_same_error_shows(sim: tuple[Path, SequenceStore, Any, Path]) -> None:
    """The check above is not vacuous: the error reaches the visibility test and refinement is what absorbs it."""
    src, exact, sensor, root = sim
    base = _iou(exact, root / "pred-exact-raw", refine_poses=False)
    noisy = _iou(_noisy(src, exact, root / "x2-raw", sensor, 2.0), root / "pred-x2-raw", refine_poses=False)
    assert base - noisy >= NO_REFINE_DROP


def test_real_kitti_frame0_with_noisy_kitti_poses(kitti_seq: Path, tmp_path: Path) -> None:
    gt = to_mos(read_label(kitti_seq / "labels" / "000000.label")) == MOS_MOVING
    sensor = get_sensor("hdl64")
    exact = _store(kitti_seq, tmp_path / "exact", sensor, "dataset")
    noisy = _noisy(kitti_seq, exact, tmp_path / "noisy", sensor, 1.0)
    moving = GeometricDetector(noisy, GeometricParams()).detect(0).mos == MOS_MOVING
    found, fp = int(np.count_nonzero(moving & gt)), int(np.count_nonzero(moving & ~gt))
    assert gt.sum() == 88
    assert found >= 85 and fp <= 20, f"{found} of 88 movers, {fp} false positives"


def test_simulate_pose_noise_changes_the_poses_only(tmp_path: Path) -> None:
    """`simulate --pose-noise SEED`: poses.txt carries the model's error, points and labels stay the same bytes."""
    from typer.testing import CliRunner

    from sgmos_tools.cli.main import app
    from sgmos_tools.io.kitti import calib_tr, camera_to_lidar, read_calib, read_poses

    runner = CliRunner()
    base = ["--frames", "3", "--sensor", "hdl64-512", "--seed", "5", "-q"]
    assert runner.invoke(app, ["simulate", str(tmp_path / "exact"), *base]).exit_code == 0
    res = runner.invoke(app, ["simulate", str(tmp_path / "gps"), *base, "--pose-noise", "4", "--pose-noise-scale", "2"])
    assert res.exit_code == 0, res.output
    a, b = (tmp_path / name / "sequences" / "00" for name in ("exact", "gps"))
    for sub in ("velodyne/000002.bin", "labels/000002.label", "times.txt", "calib.txt"):
        assert (a / sub).read_bytes() == (b / sub).read_bytes()
    tr = calib_tr(read_calib(a / "calib.txt"))
    exact, noisy = (camera_to_lidar(read_poses(d / "poses.txt"), tr) for d in (a, b))
    want = perturb_poses(exact, KITTI_GPS_INS.scaled(2.0), seed=4, times=np.arange(3) * 0.1)
    np.testing.assert_allclose(noisy, want, atol=1e-9)
    assert np.abs(noisy - exact).max() > 1e-3
    assert '"pose_noise"' in (b / "sim.json").read_text() and '"pose_noise"' not in (a / "sim.json").read_text()
    bad_scale = ["--pose-noise", "1", "--pose-noise-scale", "-1"]
    bad = runner.invoke(app, ["simulate", str(tmp_path / "bad"), *base, *bad_scale])
    assert bad.exit_code == 2 and "pose-noise-scale" in bad.output
