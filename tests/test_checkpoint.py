"""Checkpoints: round trip, untrusted input refused without running it, clear errors; import-weights."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
import torch
from network_fixtures import one_torch_thread  # noqa: F401 (autouse)
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import CheckpointError, InputError
from sgmos_tools.models.checkpoint import CHECKPOINT_VERSION, checkpoint_dict, load_checkpoint, save_checkpoint
from sgmos_tools.models.salsanext import SalsaNext
from sgmos_tools.models.sgmos import SGMOS
from sgmos_tools.pipelines.import_weights import import_weights
from sgmos_tools.sensors import Sensor

SENSOR = Sensor("tiny", 16, 128, 15.0, -15.0, means=(10.0, 1.0, 0.5, -1.0, 0.3), stds=(9.0, 8.0, 7.0, 1.0, 0.2))


class Evil:
    """Unpickling this creates a folder: proof that code ran."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def small_model(seed: int = 0) -> SGMOS:
    torch.manual_seed(seed)
    m = SGMOS(SENSOR, 2, width=4)
    with torch.no_grad():  # non-default BN statistics, so a lost buffer would show
        for mod in m.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.uniform_(-0.5, 0.5)
                mod.running_var.uniform_(0.5, 2.0)
    return m.eval()


def inputs(seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    r = torch.rand(2, 2, 5, 16, 128, generator=g) * 20
    r[:, :, 0][torch.rand(2, 2, 16, 128, generator=g) < 0.3] = -1
    T = torch.eye(4).repeat(2, 1, 1, 1)
    T[..., 0, 3] = 0.8
    return r, T


def test_round_trip_equal_outputs(tmp_path):
    model = small_model()
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, model, provenance={"epochs": 2, "store": tmp_path})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt.pt"]  # no temporary left behind
    loaded, meta = load_checkpoint(path)
    r, T = inputs()
    with torch.no_grad():
        assert torch.equal(loaded(r, T), model(r, T))
    assert meta["version"] == CHECKPOINT_VERSION
    assert meta["provenance"] == {"epochs": 2, "store": str(tmp_path)}
    assert meta["classes"]["mos"] == ["unlabeled", "static", "moving"] and len(meta["classes"]["semantic"]) == 20
    assert loaded.sensor == SENSOR and loaded.n_scans == 2 and loaded.width == 4
    torch.testing.assert_close(loaded.means.flatten(), torch.tensor(SENSOR.means))
    assert not loaded.training and all(not p.requires_grad for p in loaded.semantic.parameters())


def test_frozen_semantic_stays_in_eval_mode():
    model = small_model().train()
    assert model.mos.training and not model.semantic.training
    r, T = inputs()
    model.forward_logits(r, T).sum().backward()
    assert all(p.grad is None for p in model.semantic.parameters())
    assert any(p.grad is not None for p in model.mos.parameters())
    model.set_semantic_frozen(False)
    model.train()
    assert model.semantic.training and all(p.requires_grad for p in model.semantic.parameters())


@pytest.mark.parametrize("how", ["torch-zip", "plain-pickle"])
def test_malicious_pickle_refused_and_not_run(tmp_path, how):
    marker = tmp_path / "code-ran"
    path = tmp_path / "evil.pt"
    payload = {**checkpoint_dict(small_model(), provenance={}), "provenance": Evil(str(marker))}
    if how == "torch-zip":
        torch.save(payload, path)
    else:
        # the legacy (non-zip) torch layout is a raw pickle; no tensors, so the code object is what gets refused
        path.write_bytes(pickle.dumps({"format": "sgmos-checkpoint", "provenance": Evil(str(marker))}, protocol=2))
    with pytest.raises(CheckpointError, match="refused") as err:
        load_checkpoint(path)
    assert str(path) in str(err.value) and "mkdir" in str(err.value)  # names what it would have imported
    assert not marker.exists()
    with pytest.raises(CheckpointError, match="refused"):
        import_weights(path, tmp_path / "out.pt")
    assert not marker.exists()


def test_unknown_version_missing_keys_and_damage(tmp_path):
    good = checkpoint_dict(small_model(), provenance={})
    cases = {
        "v99.pt": ({**good, "version": 99}, "version 99 is not supported"),
        "nomos.pt": ({k: v for k, v in good.items() if k != "mos"}, "lacks: mos"),
        "bare.pt": (good["mos"], "not an sgmos-tools checkpoint"),
        "shape.pt": (
            {**good, "mos": {**good["mos"], "logits.weight": torch.zeros(5, 4, 1, 1)}},
            "shape mismatches .*logits.weight",
        ),
        "key.pt": (
            {**good, "semantic": {k: v for k, v in good["semantic"].items() if k != "upBlock2.bn3.running_var"}},
            "missing keys .*upBlock2.bn3.running_var",
        ),
    }
    for name, (obj, message) in cases.items():
        torch.save(obj, tmp_path / name)
        with pytest.raises(CheckpointError, match=message) as err:
            load_checkpoint(tmp_path / name)
        assert name in str(err.value)
    (tmp_path / "cut.pt").write_bytes((tmp_path / "v99.pt").read_bytes()[:500])
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "cut.pt")
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "none.pt")


def published_file(path, *, width=4, n_classes=20, drop=None):
    """A file laid out like the published SalsaNext weights: DataParallel keys, extra training state."""
    torch.manual_seed(3)
    net = SalsaNext(5, n_classes, width=width)
    sd = {f"module.{k}": v for k, v in net.state_dict().items() if k != drop}
    info = {"best_val_iou": np.float64(0.59), "train_update": np.int64(10)}  # numpy numbers, as training scripts leave
    torch.save({"epoch": 150, "state_dict": sd, "optimizer": {"state": {}, "param_groups": []}, "info": info}, path)
    return net


def test_import_weights_fills_semantic_module(tmp_path):
    src = tmp_path / "SalsaNext"
    net = published_file(src)
    r = import_weights(src, tmp_path / "ckpt.pt", sensor="hdl64-512")
    assert r.semantic_width == 4 and r.n_scans == 2 and r.mos.startswith("fresh")
    model, meta = load_checkpoint(tmp_path / "ckpt.pt")
    for k, v in net.state_dict().items():
        assert torch.equal(model.semantic.state_dict()[k], v), k
    assert meta["provenance"]["semantic_from"] == str(src) and model.sensor.name == "hdl64-512"
    with pytest.raises(InputError, match="exists"):
        import_weights(src, tmp_path / "ckpt.pt")
    # the MOS module of an existing checkpoint is kept
    donor = tmp_path / "donor.pt"
    save_checkpoint(donor, small_model(5), provenance={})
    import_weights(src, tmp_path / "both.pt", mos=donor)
    both, _ = load_checkpoint(tmp_path / "both.pt")
    assert both.sensor == SENSOR
    for k, v in small_model(5).mos.state_dict().items():
        assert torch.equal(both.mos.state_dict()[k], v), k


def test_import_weights_mismatches_are_clear(tmp_path):
    published_file(tmp_path / "three.pth", n_classes=3)
    with pytest.raises(CheckpointError, match="20 classes"):
        import_weights(tmp_path / "three.pth", tmp_path / "a.pt")
    published_file(tmp_path / "hole.pth", drop="resBlock3.conv2.bias")
    with pytest.raises(CheckpointError, match=r"missing keys \(e.g. resBlock3.conv2.bias\)"):
        import_weights(tmp_path / "hole.pth", tmp_path / "a.pt")
    torch.save({"state_dict": {"encoder.weight": torch.zeros(3)}}, tmp_path / "other.pth")
    with pytest.raises(CheckpointError, match="not SalsaNext weights"):
        import_weights(tmp_path / "other.pth", tmp_path / "a.pt")
    assert not (tmp_path / "a.pt").exists()


def test_import_weights_cli(tmp_path):
    published_file(tmp_path / "SalsaNext")
    runner = CliRunner()
    res = runner.invoke(app, ["import-weights", str(tmp_path / "SalsaNext"), "--out", str(tmp_path / "c.pt"), "--json"])
    assert res.exit_code == 0, res.output
    assert '"n_scans": 2' in res.output and (tmp_path / "c.pt").is_file()
    res = runner.invoke(app, ["import-weights", str(tmp_path / "missing.pth"), "--out", str(tmp_path / "d.pt")])
    assert res.exit_code == 2 and "weights file not found" in res.output
