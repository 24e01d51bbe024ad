"""LMNet as a first-class baseline: LiDAR-MOS's published weight layout (a SalsaNext state_dict with 5 + N inputs
and 3 classes, DataParallel 'module.' keys) imports, segments and evaluates end to end; `train --variant lmnet`
and every variant trains, segments and evaluates by name."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from training_fixtures import TINY, make_store, torch_one_thread  # noqa: F401 (autouse fixture)
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.models.salsanext import SalsaNext
from sgmos_tools.models.variants import VARIANTS
from sgmos_tools.projection.residual import residual_stack
from sgmos_tools.store.windows import scan_inputs

N = 2


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory):
    return make_store(tmp_path_factory.mktemp("lmnet") / "seq", frames=6, seed=3)


@pytest.fixture(scope="module")
def sensor_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sensor") / "tiny16.json"
    path.write_text(json.dumps(TINY.to_dict()))
    return path


def published_lmnet(path: Path) -> SalsaNext:
    """A file laid out like LiDAR-MOS's model_salsanext_residual_N/SalsaNext_valid_best."""
    torch.manual_seed(5)
    net = SalsaNext(5 + N, 3, width=4)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.3, 0.3)
                m.running_var.uniform_(0.5, 2.0)
    state = {f"module.{k}": v for k, v in net.state_dict().items()}
    torch.save({"epoch": 149, "state_dict": state, "info": {"best_val_iou": 0.5}}, path)
    return net.eval()


def test_published_lmnet_weights_import_and_segment(store, sensor_file: Path, tmp_path: Path) -> None:
    net = published_lmnet(tmp_path / "SalsaNext_valid_best")
    out = tmp_path / "lmnet.pt"
    runner = CliRunner()
    res = runner.invoke(
        app,
        [
            "import-weights",
            str(tmp_path / "SalsaNext_valid_best"),
            "--out",
            str(out),
            "--sensor",
            str(sensor_file),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["variant"] == "lmnet" and info["n_scans"] == N + 1
    model, meta = load_checkpoint(out)
    assert model.variant.residuals == N and model.semantic is None and meta["provenance"]["trained"]

    # the network's output for a scan is LMNet's: its SalsaNext on [RXYZI normalised, N residuals (numba)]
    t = 4
    ranges, poses = scan_inputs(store, t, N + 1)
    res_img = residual_stack(ranges, poses, N, TINY)
    img = torch.from_numpy(ranges[0])[None]
    mean = torch.tensor(TINY.means).view(1, 5, 1, 1)
    std = torch.tensor(TINY.stds).view(1, 5, 1, 1)
    x = torch.cat([(img - mean) / std * (img[:, :1] > 0), torch.from_numpy(res_img)[None]], dim=1)
    with torch.no_grad():
        want = net(x.float())
        got = model(torch.from_numpy(ranges)[None], torch.from_numpy(poses).float()[None])
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-5)

    pred = tmp_path / "pred"
    res = runner.invoke(app, ["segment", str(store.root), "--model", str(out), "--out", str(pred), "--device", "cpu"])
    assert res.exit_code == 0, res.output
    assert sorted(p.stem for p in pred.glob("*.label")) == store.names
    res = runner.invoke(app, ["evaluate", str(pred), "--gt", str(store.root), "--json"])
    assert res.exit_code == 0, res.output
    assert "iou_moving" in res.output


def test_lmnet_weights_of_the_wrong_shape_are_refused(tmp_path: Path) -> None:
    torch.save({"state_dict": SalsaNext(5, 3, width=4).state_dict()}, tmp_path / "w.pth")
    res = CliRunner().invoke(app, ["import-weights", str(tmp_path / "w.pth"), "--out", str(tmp_path / "o.pt")])
    assert res.exit_code == 2 and "LMNet (5 + N inputs" in res.output
    assert not (tmp_path / "o.pt").exists()


@pytest.mark.parametrize(
    ("args", "residuals"),
    [(["--variant", "lmnet", "--residuals", "2"], 2), (["--variant", "rxyzi-features-concat"], 0)],
)
def test_train_segment_evaluate_by_name(store, tmp_path: Path, args: list[str], residuals: int) -> None:
    out = tmp_path / "ckpt.pt"
    runner = CliRunner()
    common = ["--epochs", "1", "--width", "4", "--batch", "2", "--workers", "0", "--device", "cpu", "-q"]
    res = runner.invoke(app, ["train", str(store.root), "--out", str(out), *args, *common])
    assert res.exit_code == 0, res.output
    model, meta = load_checkpoint(out)
    assert model.variant.name == args[1] and model.variant.residuals == residuals
    assert meta["provenance"]["variant"]["name"] == args[1]
    pred = tmp_path / "pred"
    res = runner.invoke(app, ["segment", str(store.root), "--model", str(out), "--out", str(pred), "--device", "cpu"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["evaluate", str(pred), "--gt", str(store.root), "--json"])
    assert res.exit_code == 0 and "iou_moving" in res.output


def test_semantic_only_row_trains_its_semantic_module_and_refuses_a_mos_stage(store, tmp_path: Path) -> None:
    runner = CliRunner()
    common = ["--epochs", "1", "--width", "4", "--batch", "2", "--workers", "0", "--device", "cpu", "-q"]
    out = tmp_path / "sem.pt"
    res = runner.invoke(app, ["train", str(store.root), "--out", str(out), "--variant", "salsanext-movable", *common])
    assert res.exit_code == 2 and "no MOS module" in res.output
    res = runner.invoke(
        app,
        ["train", str(store.root), "--out", str(out), "--variant", "salsanext-movable", "--stage", "semantic", *common],
    )
    assert res.exit_code == 0, res.output
    model, _ = load_checkpoint(out)
    assert model.mos is None and model.variant.name == "salsanext-movable"
    res = runner.invoke(
        app, ["segment", str(store.root), "--model", str(out), "--out", str(tmp_path / "p"), "--device", "cpu"]
    )
    assert res.exit_code == 0, res.output
    assert sorted(p.stem for p in (tmp_path / "p").glob("*.label")) == store.names


def test_every_kth_scan_keeps_adjacent_previous_scans(store) -> None:
    from sgmos_tools.training.dataset import MOSDataset

    ds = MOSDataset([store], n_scans=2, every=2)
    assert [t for _, t in ds.items] == [0, 2, 4]
    sample = ds[1]  # scan 2: its previous scan is scan 1, not the previous sample (scan 0)
    assert torch.equal(sample["ranges"][1], torch.from_numpy(np.asarray(store.range_image(1))))


@pytest.fixture(scope="module")
def semantic_modules(store, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from sgmos_tools.pipelines.train import train

    root = tmp_path_factory.mktemp("semantic")
    fast = {"epochs": 1, "width": 2, "batch": 2, "workers": 0, "device": "cpu", "augment": False}
    train([store.root], root / "s.pt", stage="semantic", **fast)
    train([store.root], root / "r.pt", stage="semantic", variant="ss-rangenet-mos-salsanext", **fast)
    return {"salsanext": root / "s.pt", "rangenet": root / "r.pt"}


@pytest.mark.parametrize("name", list(VARIANTS))
def test_every_variant_trains_segments_and_evaluates_by_name(store, semantic_modules, tmp_path: Path, name: str):
    from sgmos_tools.pipelines.evaluate import evaluate_predictions
    from sgmos_tools.pipelines.segment import segment_store
    from sgmos_tools.pipelines.train import train

    v = VARIANTS[name]
    init = semantic_modules[v.semantic] if v.needs_semantic else None
    out = tmp_path / "c.pt"
    fast = {"epochs": 1, "width": 2, "batch": 2, "workers": 0, "device": "cpu", "augment": False}
    train([store.root], out, variant=name, init=init, stage="mos" if v.mos else "semantic", **fast)
    model, _ = load_checkpoint(out)
    assert model.variant == v
    seg = segment_store(store, tmp_path / "p", model_path=out, device="cpu")
    assert seg.scans == len(store) and seg.total_points == sum(store.num_points(t) for t in range(len(store)))
    iou = evaluate_predictions(tmp_path / "p", store.root).overall.as_dict()["iou_moving"]
    assert iou is not None and 0.0 <= iou <= 1.0
