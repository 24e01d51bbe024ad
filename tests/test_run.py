"""`sgmos-tools run`: a simulated KITTI folder or MCAP log to predictions and a map, with no other step."""

from __future__ import annotations

import json

import numpy as np
import pytest
from geometric_fixtures import sim_sequence
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.store import open_store
from sgmos_tools.store.predictions import read_prediction

runner = CliRunner()
FRAMES = 16


@pytest.fixture(scope="module")
def sim_seq(tmp_path_factory: pytest.TempPathFactory):
    return sim_sequence(tmp_path_factory.mktemp("run") / "sim", seed=3, frames=FRAMES, fmt="both")


def _run(args: list[str]) -> dict:
    r = runner.invoke(app, ["run", *args, "--json"])
    assert r.exit_code == 0, r.output
    return json.loads(r.output)


def test_run_kitti_folder_to_predictions_and_map(sim_seq, tmp_path):
    out = tmp_path / "out"
    rep = _run([str(sim_seq), "--out", str(out), "--sensor", "hdl64-512", "--poses", "dataset"])
    (seq,) = rep["sequences"]
    assert seq["scans"] == FRAMES and seq["method"] == "geometric" and seq["resumed_scans"] == 0
    assert 0.0 < seq["moving_fraction"] < 0.5
    store = open_store(out / "store")
    assert len(store.names) == FRAMES
    moving = 0
    for i, name in enumerate(store.names):
        pred = read_prediction(store.predictions_dir, name, expected=store.num_points(i))
        moving += int(np.count_nonzero(pred == 251))
    assert moving == seq["moving_points"] > 0
    xyz, _ = read_cloud(out / "map.ply")
    assert xyz.shape[0] == seq["map_points"] > 1000
    assert str(out / "map.ply") in rep["files"]
    assert set(rep["stage_seconds"]) == {"preprocess", "segment", "build-map"}

    again = _run([str(sim_seq), "--out", str(out), "--sensor", "hdl64-512", "--poses", "dataset"])
    assert again["sequences"][0]["resumed_scans"] == FRAMES
    assert again["sequences"][0]["moving_points"] == seq["moving_points"]


def test_run_from_a_simulated_mcap_log(sim_seq, tmp_path):
    """The simulator's MCAP log, as straight from a sensor: poses from KISS-ICP, labels from the 'label' field."""
    log = sim_seq.parents[1] / "sim.mcap"
    out = tmp_path / "out"
    rep = _run([str(log), "--out", str(out), "--sensor", "hdl64-512"])
    (seq,) = rep["sequences"]
    assert seq["scans"] == FRAMES and seq["moving_points"] > 0
    store = open_store(out / "store")
    assert store.has_labels and store.manifest["poses_source"] == "kiss-icp"
    xyz, _ = read_cloud(out / "map.ply")
    assert xyz.shape[0] == seq["map_points"] > 1000


@pytest.mark.parametrize(("forced", "raw"), [(1, 9), (2, 251)])
def test_run_with_a_checkpoint_uses_the_network(sim_seq, tmp_path, forced: int, raw: int):
    """A checkpoint whose MOS logits are a constant bias towards one class: every point gets that class's label."""
    import torch

    from sgmos_tools.models.checkpoint import save_checkpoint
    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.sensors import get_sensor

    torch.manual_seed(0)
    model = SGMOS(get_sensor("hdl64-512"), 2, width=4).eval()
    with torch.no_grad():
        model.mos.logits.weight.zero_()
        model.mos.logits.bias.fill_(-20.0)
        model.mos.logits.bias[forced] = 20.0
    ckpt = tmp_path / "forced.pt"
    save_checkpoint(ckpt, model, provenance={"test": f"logits forced to class {forced}"})
    out = tmp_path / "out"
    args = [str(sim_seq), "--out", str(out), "--sensor", "hdl64-512", "--poses", "dataset", "--frames", "0:2"]
    rep = _run([*args, "--model", str(ckpt), "--device", "cpu"])
    (seq,) = rep["sequences"]
    assert seq["method"] == "network" and seq["scans"] == 2
    store = open_store(out / "store")
    assert len(store.names) == 2
    for i, name in enumerate(store.names):
        pred = read_prediction(store.predictions_dir, name, expected=store.num_points(i))
        assert pred.size == store.num_points(i) > 1000
        np.testing.assert_array_equal(np.unique(pred), [raw])


def test_run_reports_bad_input_in_one_line(tmp_path):
    r = runner.invoke(app, ["run", str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "not found" in r.output and "Traceback" not in r.output


def test_run_warns_when_a_sequence_is_too_short_for_the_geometric_method(sim_seq, tmp_path):
    # two scans: no point can have two other scans that saw through it, so nothing can come out moving; say so
    args = ["--sensor", "hdl64-512", "--poses", "dataset", "--no-map"]
    short = _run([str(sim_seq), "--out", str(tmp_path / "short"), "--frames", "0:2", *args])
    assert short["sequences"][0]["scans"] == 2 and short["sequences"][0]["moving_points"] == 0
    (w,) = [w for w in short["warnings"] if "gets no moving labels" in w]
    assert "2 scan(s)" in w and "3 scans or more" in w
    enough = _run([str(sim_seq), "--out", str(tmp_path / "enough"), "--frames", "0:3", *args])
    assert not any("gets no moving labels" in w for w in enough["warnings"])


@pytest.mark.parametrize(("flag", "want"), [([], True), (["--no-refine-poses"], False)])
def test_run_with_the_network_refines_poses_unless_told_not_to(sim_seq, tmp_path, flag: list[str], want: bool):
    out = tmp_path / "out"
    args = [str(sim_seq), "--out", str(out), "--sensor", "hdl64-512", "--poses", "dataset", "--frames", "0:3"]
    rep = _run([*args, "--model", "demo", "--device", "cpu", "--no-map", *flag])
    assert rep["sequences"][0]["method"] == "network"
    meta = json.loads((open_store(out / "store").predictions_dir / "meta.json").read_text())
    assert meta["refine_poses"] is want
