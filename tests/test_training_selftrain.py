"""Self-training end to end on the CPU: `train --labels geometric` labels the store with the model-free method
(resumable, into STORE/predictions-geometric/) and trains the network on those labels; `--labels DIR` too."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from training_fixtures import make_store, torch_one_thread  # noqa: F401 (autouse fixture)
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.io.kitti import read_label
from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.pipelines.train import GEOMETRIC_DIR, train

ARGS = ["--width", "4", "--batch", "4", "--workers", "0", "--device", "cpu", "--no-augment", "--quiet"]


def test_self_training_from_geometric_labels(tmp_path: Path) -> None:
    store = make_store(tmp_path / "store", frames=6, seed=3)
    out = tmp_path / "student.pt"
    cmd = ["train", str(store.root), "--labels", "geometric", "--confidence", "0.2", "--epochs", "1"]
    res = CliRunner().invoke(app, [*cmd, "--out", str(out), *ARGS])
    assert res.exit_code == 0, res.output
    geo = store.root / GEOMETRIC_DIR
    labels = sorted(geo.glob("*.label"))
    assert len(labels) == 6 and len(list(geo.glob("*.prob.npy"))) == 6
    moving = sum(int((read_label(f) == 251).sum()) for f in labels)
    assert moving > 0  # the teacher found the moving cars, so the student saw moving targets
    _, meta = load_checkpoint(out)
    prov = meta["provenance"]
    assert prov["labels"] == "geometric" and prov["confidence"] == 0.2
    assert prov["class_weights"][2] > prov["class_weights"][1]
    # the student learnt from the teacher's labels, which differ from the ground truth the store also holds
    from sgmos_tools.training.dataset import PointLabels

    assert prov["class_weights"] == _weights_from(store, PointLabels(store, geo, confidence=0.2))
    assert prov["class_weights"] != _weights_from(store, PointLabels(store))
    # a second run reuses the geometric labels (resumable), it does not recompute them
    stamps = {f.name: f.stat().st_mtime_ns for f in labels}
    res = CliRunner().invoke(app, [*cmd, "--out", str(tmp_path / "again.pt"), *ARGS])
    assert res.exit_code == 0, res.output
    assert {f.name: f.stat().st_mtime_ns for f in geo.glob("*.label")} == stamps


def _weights_from(store, labels) -> list[float]:
    from sgmos_tools.training.dataset import MOSDataset
    from sgmos_tools.training.loss import class_weights

    return class_weights(MOSDataset([store], labels=[labels], n_scans=2).class_counts()).tolist()


def test_training_on_a_predictions_folder(tmp_path: Path) -> None:
    """Labels that differ from the ground truth (the parked car and the left buildings called moving, the driving
    cars static): the run's class weights are those of the folder's labels, not of the store's ground truth."""
    from sgmos_tools.training.dataset import PointLabels

    store = make_store(tmp_path / "store", frames=4, seed=4)
    folder = tmp_path / "mine"
    folder.mkdir()
    differ = 0
    for t, name in enumerate(store.names):
        gt = store.labels(t)
        left = store.points(t)[:, 1] > 7.5
        raw = np.where((gt == 10) | ((gt == 50) & left), 251, 9).astype(np.uint32)
        differ += int(((raw == 251) != (gt == 252)).sum())
        (folder / f"{name}.label").write_bytes(raw.tobytes())
    assert differ > 1000
    r = train(
        [store.root],
        tmp_path / "f.pt",
        epochs=1,
        labels=str(folder),
        width=4,
        batch=4,
        workers=0,
        device="cpu",
        augment=False,
    )
    assert len(r.history) == 1 and r.class_weights[2] > 0
    mine, truth = _weights_from(store, PointLabels(store, folder)), _weights_from(store, PointLabels(store))
    assert r.class_weights == mine and mine != truth
    # a labels file of the wrong length names the file
    (folder / "000001.label").write_bytes(b"\0" * 8)
    res = CliRunner().invoke(
        app, ["train", str(store.root), "--labels", str(folder), "--out", str(tmp_path / "g.pt"), *ARGS]
    )
    assert res.exit_code == 2 and "000001.label" in res.stderr
