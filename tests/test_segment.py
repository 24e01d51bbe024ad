"""`segment` with a checkpoint: one SemanticKITTI .label per scan in point order, probabilities, resume, refusals."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from training_fixtures import TINY, make_store, scan_permutation, torch_one_thread  # noqa: F401 (autouse fixture)
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import CheckpointError, ConfigError, StoreError
from sgmos_tools.io.kitti import read_label
from sgmos_tools.pipelines.segment import segment, segment_store
from sgmos_tools.pipelines.train import train


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("segment")
    store = make_store(root / "store", frames=5, seed=11)
    ckpt = root / "ckpt.pt"
    train([store.root], ckpt, epochs=1, width=4, batch=5, workers=0, device="cpu", augment=False)
    other = root / "other.pt"
    train([store.root], other, epochs=1, width=4, batch=5, workers=0, device="cpu", augment=False, seed=1)
    return store.root, ckpt, other


def test_writes_every_scan_in_point_order(setup, tmp_path: Path) -> None:
    store_root, ckpt, _ = setup
    from sgmos_tools.store import open_store

    store = open_store(store_root)
    out = tmp_path / "pred"
    r = segment_store(store, out, model_path=ckpt, device="cpu", batch=2, save_prob=True)
    assert r.scans == 5 and r.skipped == 0 and r.out_dir == out
    # the same scans with their points shuffled: every point's label and probability follow the point
    shuffled = make_store(tmp_path / "shuffled", frames=5, seed=11, permute=3)
    out2 = tmp_path / "pred-shuffled"
    segment_store(shuffled, out2, model_path=ckpt, device="cpu", batch=2, save_prob=True)
    assert len(store.names) == len(shuffled.names) == 5
    for t, name in enumerate(store.names):
        perm = scan_permutation(t, store.num_points(t), 3)
        prob = np.load(out / f"{name}.prob.npy")
        assert not np.array_equal(prob[perm], prob)  # the figure tells points apart, so a wrong order shows
        np.testing.assert_array_equal(np.load(out2 / f"{name}.prob.npy"), prob[perm])
        np.testing.assert_array_equal(read_label(out2 / f"{name}.label"), read_label(out / f"{name}.label")[perm])
    total = moving = 0
    for t, name in enumerate(store.names):
        lab = read_label(out / f"{name}.label")
        assert lab.shape == (store.num_points(t),)
        assert set(np.unique(lab)) <= {9, 251}
        prob = np.load(out / f"{name}.prob.npy")
        assert prob.shape == lab.shape and prob.dtype == np.float16
        assert ((prob >= 0) & (prob <= 1)).all()
        total += lab.size
        moving += int((lab == 251).sum())
    assert (r.total_points, r.moving_points) == (total, moving)
    assert (out / "meta.json").is_file()


def test_batch_size_does_not_change_the_result(setup, tmp_path: Path) -> None:
    store_root, ckpt, _ = setup
    segment_store(store_root, tmp_path / "a", model_path=ckpt, device="cpu", batch=1)
    segment_store(store_root, tmp_path / "b", model_path=ckpt, device="cpu", batch=4)
    files = sorted((tmp_path / "a").glob("*.label"))
    assert [f.name for f in files] == [f"{i:06d}.label" for i in range(5)]
    for f in files:
        np.testing.assert_array_equal(read_label(f), read_label(tmp_path / "b" / f.name))


def test_resume_skips_done_scans_and_refuses_other_settings(setup, tmp_path: Path) -> None:
    store_root, ckpt, other = setup
    out = tmp_path / "pred"
    segment_store(store_root, out, model_path=ckpt, device="cpu")
    (out / "000002.label").unlink()
    stamps = {f.name: f.stat().st_mtime_ns for f in out.glob("*.label")}
    os.utime(out / "000000.label", ns=(1, 1))  # a rewrite would change this
    r = segment_store(store_root, out, model_path=ckpt, device="cpu")
    assert r.skipped == 4 and (out / "000002.label").is_file()
    assert (out / "000000.label").stat().st_mtime_ns == 1
    assert all((out / n).stat().st_mtime_ns == s for n, s in stamps.items() if n != "000000.label")
    with pytest.raises(StoreError, match="other settings"):
        segment_store(store_root, out, model_path=other, device="cpu")
    r = segment_store(store_root, out, model_path=other, device="cpu", force=True)
    assert r.skipped == 0


def test_store_default_output_and_cli(setup, tmp_path: Path) -> None:
    store_root, ckpt, _ = setup
    import shutil

    store = tmp_path / "store"
    shutil.copytree(store_root, store)
    res = CliRunner().invoke(app, ["segment", str(store), "--model", str(ckpt), "--device", "cpu", "--quiet"])
    assert res.exit_code == 0, res.output
    assert len(list((store / "predictions").glob("*.label"))) == 5
    assert "scans/s" in res.stderr
    res = CliRunner().invoke(app, ["segment", str(store), "--model", str(ckpt), "--device", "cpu", "--quiet"])
    assert res.exit_code == 0 and "5 already done" in res.stderr
    # evaluate reads the store's predictions against its labels
    res = CliRunner().invoke(app, ["evaluate", str(store), "--gt", str(store), "--json"])
    assert res.exit_code == 0 and '"iou_moving"' in res.stdout


def test_refusals(setup, tmp_path: Path) -> None:
    store_root, ckpt, _ = setup
    other_sensor = make_store(tmp_path / "wide", frames=1, seed=1, sensor=TINY.with_resolution(16, 256))
    with pytest.raises(CheckpointError, match="16x128 range images, the store holds 16x256"):
        segment_store(other_sensor, tmp_path / "p", model_path=ckpt, device="cpu")
    with pytest.raises(CheckpointError, match="checkpoint not found"):
        segment_store(store_root, tmp_path / "p", model_path=tmp_path / "none.pt", device="cpu")
    with pytest.raises(ConfigError, match="needs --model"):
        segment(store_root, tmp_path / "p", method="network")
    with pytest.raises(ConfigError, match="--method must be"):
        segment(store_root, tmp_path / "p", method="magic", model_path=ckpt)
    with pytest.raises(ConfigError, match="--batch"):
        segment_store(store_root, tmp_path / "p", model_path=ckpt, device="cpu", batch=0)
    res = CliRunner().invoke(app, ["segment", str(tmp_path / "nostore"), "--model", str(ckpt)])
    assert res.exit_code == 2 and "not a sequence store" in res.stderr
