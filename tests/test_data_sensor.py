"""The sensor comes from the data where the data says it (the two user stories of issue 10)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import ConfigError
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.sim import make_sequence
from sgmos_tools.store import SequenceStore

runner = CliRunner()


@pytest.fixture(scope="module")
def sim512(tmp_path_factory):
    return make_sequence(tmp_path_factory.mktemp("sim") / "sim", frames=2, sensor="hdl64-512", seed=2)


def test_preprocess_of_a_simulation_takes_sim_json_sensor(sim512, tmp_path):
    (r,) = preprocess_input(sim512, tmp_path / "a", poses="dataset", workers=1)
    assert (r.store.sensor.H, r.store.sensor.W) == (64, 512)
    root = sim512.parents[1]  # the dataset root above sequences/00 finds it too
    (r2,) = preprocess_input(root, tmp_path / "b", poses="dataset", workers=1)
    assert r2.store.sensor.W == 512


def test_a_sensor_that_does_not_fit_is_refused_unless_forced(sim512, tmp_path):
    res = runner.invoke(app, ["preprocess", str(sim512), "--out", str(tmp_path / "c"), "--sensor", "hdl64"])
    assert res.exit_code == 2
    assert "sim.json" in res.output and "hdl64-512" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "c").exists()
    with pytest.raises(ConfigError):
        preprocess_input(sim512, tmp_path / "d", sensor="hdl64", poses="dataset")
    (r,) = preprocess_input(sim512, tmp_path / "e", sensor="hdl64", poses="dataset", force=True, workers=1)
    assert r.store.sensor.W == 2048


def test_ouster_metadata_beside_the_data_is_used(ouster_root, tmp_path):
    (r,) = preprocess_input(ouster_root / "sequences" / "00", tmp_path / "o", poses="dataset", workers=1)
    m = SequenceStore(r.store.root).manifest["sensor"]
    assert (m["H"], m["W"], m["projection"]) == (128, 1024, "beams")
    assert (
        m["beams"]["elevation"]
        == json.loads((ouster_root / "OS-1-128_v2.3.0_1024x10.json").read_text())["beam_altitude_angles"]
    )


def test_run_with_a_model_preprocesses_at_the_checkpoints_size(kitti_seq, tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(
        app, ["run", str(kitti_seq), "--out", str(out), "--model", "demo", "--frames", "0:2", "--no-map", "--quiet"]
    )
    assert res.exit_code == 0, res.output
    store = SequenceStore(out / "store")
    assert (store.sensor.H, store.sensor.W) == (64, 512)


def test_geometric_run_on_ouster_uses_its_table_in_uniform_images_at_the_tuned_width(ouster_root, tmp_path):
    """The table's 1024 columns become 512 uniform ones: the width the geometric method's settings were tuned at."""
    from sgmos_tools.detect import GeometricDetector

    out = tmp_path / "run"
    res = runner.invoke(app, ["run", str(ouster_root / "sequences" / "00"), "--out", str(out), "--no-map", "--quiet"])
    assert res.exit_code == 0, res.output
    s = SequenceStore(out / "store").sensor
    assert (s.H, s.W, s.projection) == (128, 512, "uniform") and s.beams is not None
    (beams,) = preprocess_input(ouster_root / "sequences" / "00", tmp_path / "b", poses="dataset", workers=1)
    with pytest.raises(ConfigError, match="uniform range images"):
        GeometricDetector(beams.store)


def test_declared_table_fits_in_other_columns_only_as_itself_in_uniform_images(tmp_path):
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.sensors.declared import check_declared

    table = get_sensor("hdl64e-beams")
    declared = (table, tmp_path / "meta.json")
    check_declared(table.with_projection("uniform").with_resolution(W=512), declared, force=False)
    with pytest.raises(ConfigError, match="does not fit the data"):
        check_declared(table.with_resolution(W=512), declared, force=False)  # the table's own layout: its columns
    with pytest.raises(ConfigError, match="does not fit the data"):
        other = get_sensor("os1-64-beams").with_projection("uniform").with_resolution(W=512)  # 64 beams, not these
        check_declared(other, declared, force=False)
    check_declared(get_sensor("hdl64-512"), declared, force=True)
