"""--labels resolved in one place (store/scan_labels.resolve_labels): every value, every refusal, and 'auto' choosing
predictions or ground truth, through the API and, for one refusal, through each command's CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from map_fixtures import make_store
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import ConfigError, InputError, StoreError
from sgmos_tools.store import SequenceStore, open_store
from sgmos_tools.store.scan_labels import ScanLabels, resolve_labels
from sgmos_tools.viz import label_source

BOTH = ("auto", "none")


def _raw(folder: Path, name: str) -> np.ndarray:
    """A .label file read here, apart from the code under test."""
    return np.fromfile(folder / f"{name}.label", dtype="<u4")


def _write_folder(store: SequenceStore, folder: Path, value: int, names: list[str] | None = None) -> Path:
    """``value`` for every point of scans ``names`` (default all), as SemanticKITTI .label files."""
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(store.names):
        if names is None or name in names:
            np.full(store.num_points(i), value, dtype="<u4").tofile(folder / f"{name}.label")
    return folder


def _without_ground_truth(store: SequenceStore) -> SequenceStore:
    manifest = store.root / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"has_labels": true', '"has_labels": false'))
    return open_store(store.root)


@pytest.fixture()
def store(tmp_path: Path) -> SequenceStore:
    return make_store(tmp_path / "store", n_scans=3, n_static=300, n_moving=40)


def test_each_value_reads_its_own_files(store: SequenceStore, tmp_path: Path) -> None:
    _write_folder(store, store.predictions_dir, 251)
    other = _write_folder(store, tmp_path / "other", 9)
    gt = resolve_labels(store, "ground-truth")
    preds = resolve_labels(store, "predictions")
    folder = resolve_labels(store, other)
    assert gt is not None and preds is not None and folder is not None
    assert (gt.kind, preds.kind, folder.kind) == ("ground-truth", "predictions", "folder")
    assert (gt.describe(), preds.describe(), folder.describe()) == ("ground-truth", "predictions", str(other))
    for i, name in enumerate(store.names):
        np.testing.assert_array_equal(gt.raw(i), _raw(store.root / "labels", name))
        assert (preds.raw(i) == 251).all() and (folder.raw(i) == 9).all()
        assert gt.raw(i).size == store.num_points(i)
    assert resolve_labels(store, "none", keywords=BOTH) is None
    # ScanLabels itself (build-map's call) takes the same three values
    assert ScanLabels(store, "ground-truth").folder == store.root / "labels"


def test_keywords_a_command_does_not_take_are_folder_names(store: SequenceStore, tmp_path: Path) -> None:
    for word in BOTH:
        with pytest.raises(ConfigError, match=rf"'{word}' is none of these \(no such folder\)"):
            resolve_labels(store, word)
    assert resolve_labels(store, "auto", keywords=("auto",)) is not None  # with the keyword it is taken


def test_missing_folder_names_the_value_and_the_choices(store: SequenceStore, tmp_path: Path) -> None:
    nope = tmp_path / "nope"
    with pytest.raises(ConfigError) as e:
        resolve_labels(store, nope, keywords=BOTH)
    msg = str(e.value)
    assert str(nope) in msg and "'predictions', 'ground-truth', 'auto', 'none' or a folder of .label files" in msg
    with pytest.raises(ConfigError, match=r"^--semantics must be 'predictions', 'ground-truth' or a folder"):
        resolve_labels(store, nope, what="--semantics")
    with pytest.raises(InputError, match=r"store/predictions: no predictions; run `sgmos-tools segment STORE`"):
        resolve_labels(store, "predictions")


def test_a_store_without_ground_truth(store: SequenceStore) -> None:
    bare = _without_ground_truth(store)
    with pytest.raises(StoreError) as e:
        resolve_labels(bare, "ground-truth")
    assert str(e.value) == (
        f"{bare.root}: has no ground-truth labels (its source had none); "
        "use --labels predictions or a folder of .label files"
    )
    with pytest.raises(StoreError, match=r"use --labels predictions, a folder of \.label files or none$"):
        resolve_labels(bare, "ground-truth", keywords=BOTH)
    # auto: nothing to pick; render draws no labels, export refuses
    assert resolve_labels(bare, "auto", keywords=BOTH) is None
    with pytest.raises(InputError, match="has neither predictions nor ground truth"):
        resolve_labels(bare, "auto", keywords=("auto",))


def test_auto_prefers_predictions_then_ground_truth(store: SequenceStore) -> None:
    def auto(frame: int | None = None) -> str:
        source = resolve_labels(store, "auto", keywords=BOTH, frame=frame)
        assert source is not None
        return source.kind

    assert auto() == auto(0) == "ground-truth"
    _write_folder(store, store.predictions_dir, 251, names=[store.names[0]])
    # without a frame the folder decides (export), with one that scan's file (render)
    assert (auto(), auto(0), auto(1)) == ("predictions", "predictions", "ground-truth")
    source = resolve_labels(store, "auto", keywords=BOTH, frame=0)
    assert source is not None and (source.raw(0) == 251).all()
    # render's names for the same choices (they are drawn into the pictures)
    assert label_source(store, "auto", 0)[0] == "predictions (predictions)"
    assert label_source(store, "auto", 1)[0] == "ground truth"
    assert label_source(store, "none") == ("none", None)
    bare = _without_ground_truth(store)
    assert label_source(bare, "auto", 1) == ("none", None)
    assert label_source(bare, "auto", 0)[0] == "predictions (predictions)"


@pytest.mark.parametrize(
    "command",
    [
        ["build-map", "--drop-moving", "--out", "{tmp}/m.ply"],
        ["render", "--out", "{tmp}/r.png"],
        ["export", "--no-map", "--out", "{tmp}/e.mcap"],
    ],
)
def test_every_command_refuses_a_missing_folder_alike(store: SequenceStore, tmp_path: Path, command: list[str]) -> None:
    args = [a.replace("{tmp}", str(tmp_path)) for a in command]
    res = CliRunner().invoke(app, [args[0], str(store.root), *args[1:], "--labels", str(tmp_path / "nope")])
    assert res.exit_code == 2, res.output
    assert "--labels must be 'predictions', 'ground-truth'" in res.output and "Traceback" not in res.output
    assert f"'{tmp_path / 'nope'}' is none of these (no such folder)" in " ".join(res.output.split())
    assert not any(tmp_path.glob("[mre].*"))
