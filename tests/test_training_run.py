"""`train` end to end on tiny synthetic stores: the loss falls, checkpoints and states are written and resume,
the semantic stage trains only the semantic module, bad options fail clearly, DDP runs on the CPU."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from sgmos_tools.cli.main import app
from sgmos_tools.pipelines.train import state_path_for, train
from training_fixtures import make_store, torch_one_thread  # noqa: F401 (autouse fixture)
from typer.testing import CliRunner

from sgmos_tools.errors import CheckpointError, ConfigError, InputError
from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.training.loop import TrainConfig, load_state, lr_for

FAST = {"width": 4, "batch": 2, "workers": 0, "device": "cpu"}


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("train-run")
    return make_store(root / "train", frames=12, seed=7).root, make_store(root / "val", frames=4, seed=8).root


def test_two_epochs_lower_the_loss_and_keep_the_best(stores, tmp_path: Path) -> None:
    train_root, val_root = stores
    out = tmp_path / "ckpt.pt"
    r = train([train_root], out, val=val_root, epochs=2, augment=False, **FAST)
    losses = [h["loss"] for h in r.history]
    assert len(losses) == 2 and losses[1] < losses[0]
    assert r.class_weights[0] == 0 and r.class_weights[2] > r.class_weights[1] > 0
    model, meta = load_checkpoint(out)
    assert meta["provenance"]["epoch"] == r.best_epoch
    assert meta["provenance"]["val"] == pytest.approx(r.best_val)
    assert model.width == 4 and model.sensor.H == 16
    state = load_state(state_path_for(out))
    assert state["epoch"] == 2 and len(state["history"]) == 2


def test_resume_continues_from_the_state(stores, tmp_path: Path) -> None:
    train_root, _ = stores
    out = tmp_path / "ckpt.pt"
    first = train([train_root], out, epochs=1, augment=False, **FAST)
    assert len(first.history) == 1
    second = train([train_root], out, epochs=2, resume=state_path_for(out), augment=False, **FAST)
    assert second.resumed_from == 1
    assert [h["epoch"] for h in second.history] == [1, 2]
    assert second.history[0]["loss"] == pytest.approx(first.history[0]["loss"])
    assert load_state(state_path_for(out))["epoch"] == 2


def test_semantic_stage_trains_only_the_semantic_module(stores, tmp_path: Path) -> None:
    train_root, val_root = stores
    out = tmp_path / "sem.pt"
    torch.manual_seed(0)
    r = train([train_root], out, val=val_root, epochs=1, stage="semantic", augment=False, seed=4, **FAST)
    assert r.best_val is not None and 0.0 <= r.best_val <= 1.0
    trained, _ = load_checkpoint(out)
    # a fresh network from the same seed has the same MOS weights and other semantic weights
    from sgmos_tools.models.sgmos import SGMOS

    torch.manual_seed(4)
    fresh = SGMOS(trained.sensor, 2, width=4)
    mos_same = all(torch.equal(a, b) for a, b in zip(fresh.mos.parameters(), trained.mos.parameters(), strict=True))
    sem_same = all(
        torch.equal(a, b) for a, b in zip(fresh.semantic.parameters(), trained.semantic.parameters(), strict=True)
    )
    assert mos_same and not sem_same
    # and a MOS stage can start from it, keeping its semantic module
    out2 = tmp_path / "mos.pt"
    train([train_root], out2, epochs=1, init=out, augment=False, **FAST)
    mos_model, _ = load_checkpoint(out2)
    for a, b in zip(mos_model.semantic.state_dict().values(), trained.semantic.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_warm_up_then_decay() -> None:
    cfg = TrainConfig(epochs=5)
    assert lr_for(cfg, 0, 0, 10) == pytest.approx(0.001)
    assert lr_for(cfg, 0, 9, 10) == pytest.approx(0.01)
    assert lr_for(cfg, 1, 3, 10) == pytest.approx(0.01)
    assert lr_for(cfg, 3, 0, 10) == pytest.approx(0.01 * 0.99**2)


def test_bad_options_fail_clearly(stores, tmp_path: Path) -> None:
    train_root, _ = stores
    with pytest.raises(ConfigError, match="--out must name a .pt"):
        train([train_root], tmp_path / "x.bin", epochs=1, **FAST)
    with pytest.raises(ConfigError, match="--epochs"):
        train([train_root], tmp_path / "x.pt", epochs=0, **FAST)
    with pytest.raises(ConfigError, match="semantic"):
        train([train_root], tmp_path / "x.pt", epochs=1, stage="semantic", labels="geometric", **FAST)
    with pytest.raises(CheckpointError, match="training state file not found"):
        train([train_root], tmp_path / "x.pt", epochs=1, resume=tmp_path / "none.state.pt", **FAST)
    bad = tmp_path / "bad.state.pt"
    bad.write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a loadable training state"):
        train([train_root], tmp_path / "x.pt", epochs=1, resume=bad, **FAST)
    with pytest.raises(InputError, match="labels folder not found"):
        train([train_root], tmp_path / "x.pt", epochs=1, labels=str(tmp_path / "nolabels"), **FAST)
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="no CUDA"):
            train([train_root], tmp_path / "x.pt", epochs=1, **{**FAST, "device": "cuda"})
    res = CliRunner().invoke(app, ["train", str(tmp_path / "nostore"), "--out", str(tmp_path / "x.pt")])
    assert res.exit_code == 2 and "not a sequence store" in res.stderr


def test_cli_train_one_epoch(stores, tmp_path: Path) -> None:
    train_root, val_root = stores
    out = tmp_path / "cli.pt"
    args = ["train", str(train_root), "--val", str(val_root), "--epochs", "1", "--out", str(out)]
    args += ["--width", "4", "--batch", "4", "--workers", "1", "--device", "cpu", "--quiet"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert out.is_file() and "best validation moving IoU (points, after kNN)" in " ".join(res.stderr.split())
    res = CliRunner().invoke(app, [*args, "--threads", "-1"])
    assert res.exit_code == 2 and "--threads must be 0" in res.stderr


def test_validation_names_its_metric_and_shows_progress(stores) -> None:
    import contextlib

    from sgmos_tools.pipelines.train import VAL_METRIC, make_validator

    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.store import open_store

    class Recorder:
        def __init__(self) -> None:
            self.tasks: list[list] = []

        @contextlib.contextmanager
        def task(self, description: str, total: int | None = None, unit: str = "scans"):
            rec = [description, total, 0]
            self.tasks.append(rec)

            class Bar:
                def advance(self, n: int = 1) -> None:
                    rec[2] += n

                def set_total(self, total: int | None) -> None:
                    rec[1] = total

            yield Bar()

        def log(self, message: str) -> None:
            pass

    val = open_store(stores[1])
    model = SGMOS(val.sensor, n_scans=2, width=4)
    for stage in ("mos", "semantic"):
        progress = Recorder()
        validate = make_validator(val, stage, torch.device("cpu"), 2, progress)
        figure = validate(model)
        assert validate.metric == VAL_METRIC[stage] and 0.0 <= figure <= 1.0
        assert progress.tasks == [["validation", len(val), len(val)]]  # one bar, every scan advanced


def test_distributed_data_parallel_on_cpu(stores, tmp_path: Path) -> None:
    """Two gloo processes under torchrun: each trains on half of every epoch, rank 0 writes."""
    train_root, _ = stores
    out = tmp_path / "ddp.pt"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29571"]
    cmd += ["-m", "sgmos_tools.cli.main", "train", str(train_root), "--epochs", "1", "--out", str(out)]
    cmd += ["--width", "4", "--batch", "2", "--workers", "0", "--device", "cpu", "--no-augment", "--quiet"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    _, meta = load_checkpoint(out)
    assert meta["provenance"]["world_size"] == 2
    assert load_state(state_path_for(out))["epoch"] == 1
