"""`render`: range-image and bird's-eye PNGs of simulated and real stores, with every label source."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.errors import ConfigError, StoreError
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.pipelines.render import render
from sgmos_tools.sim import make_sequence
from sgmos_tools.store import open_store
from sgmos_tools.store.predictions import prepare_predictions_dir, write_prediction
from sgmos_tools.viz.colors import MOVING_CLASS_RGB, MOVING_RGB

SENSOR = "hdl64-512"


@pytest.fixture(scope="module")
def sim_store(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("render")
    seq = make_sequence(root / "sim", frames=4, sensor=SENSOR, seed=0)
    (r,) = preprocess_input(seq, root / "store", sensor=SENSOR, poses="dataset")
    return r.store.root


def _rgb(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


def test_frame_picture_shows_range_classes_and_moving_points(sim_store, tmp_path):
    out = tmp_path / "frame.png"
    r = render(sim_store, out, frame=2, width=512)
    assert r["labels"] == "ground truth" and r["size"][0] == 512
    img = _rgb(out)
    assert img.shape[1] == 512 and img.shape[0] == 3 * (64 * 2 + 16)  # three panels of 64 rows scaled x2
    mos = img[-128:]
    red = np.all(mos == MOVING_RGB, axis=-1)
    store = open_store(sim_store)
    moving_points = ((store.labels(2) & 0xFFFF) >= 252).sum()
    assert moving_points > 0 and red.sum() > 0
    assert out.stat().st_size < 300_000
    # the same call gives the same bytes
    render(sim_store, tmp_path / "again.png", frame=2, width=512)
    assert (tmp_path / "again.png").read_bytes() == out.read_bytes()


def test_bev_picture_colours_moving_points_by_class(sim_store, tmp_path):
    out = tmp_path / "bev.png"
    r = render(sim_store, out, bev=True, size=400)
    assert r["kind"] == "bev" and r["scans"] == 4
    img = _rgb(out)
    assert img.shape == (400, 400, 3)
    body = img[20:-70]  # without title and legend
    car = np.all(body == MOVING_CLASS_RGB[252], axis=-1).sum()
    assert car > 20
    grey = (body[..., 0] == body[..., 1]) & (body[..., 1] == body[..., 2]) & (body[..., 0] > 40)
    assert grey.sum() > 5000


def test_predictions_are_drawn_when_present(sim_store, tmp_path):
    store = open_store(sim_store)
    pred = tmp_path / "pred"
    prepare_predictions_dir(pred, {"method": "test"})
    for i in range(len(store)):
        mos = np.full(store.num_points(i), 1)
        mos[: store.num_points(i) // 2] = 2
        write_prediction(pred, store.names[i], mos)
    r = render(sim_store, tmp_path / "p.png", frame=1, labels=str(pred))
    assert r["labels"].startswith("predictions")
    img = _rgb(tmp_path / "p.png")
    assert img.shape[0] == 2 * (64 * 2 + 16)  # range + moving/static only: predictions carry no classes
    r = render(sim_store, tmp_path / "pb.png", bev=True, labels=str(pred), size=300)
    assert np.all(_rgb(tmp_path / "pb.png") == MOVING_RGB, axis=-1).sum() > 100


def test_real_kitti_store_without_full_labels(kitti_seq, tmp_path):
    (r,) = preprocess_input(kitti_seq, tmp_path / "real", sensor="hdl64", poses="dataset", frames="0:3")
    res = render(r.store.root, tmp_path / "real.png", frame=1)
    assert res["labels"] == "none"
    assert _rgb(tmp_path / "real.png").shape[0] == 64 * 2 + 16
    assert render(r.store.root, tmp_path / "real_bev.png", bev=True, size=300)["scans"] == 3
    with pytest.raises(StoreError, match="no ground-truth labels"):
        render(r.store.root, tmp_path / "x.png", labels="ground-truth")


def test_bad_requests_fail_with_one_line(sim_store, tmp_path):
    with pytest.raises(ConfigError, match="out of range"):
        render(sim_store, tmp_path / "x.png", frame=99)
    with pytest.raises(ConfigError, match=r"\.png"):
        render(sim_store, tmp_path / "x.jpg")
    runner = CliRunner()
    res = runner.invoke(app, ["render", str(sim_store), "--frame", "1", "--out", str(tmp_path / "c.png")])
    assert res.exit_code == 0 and (tmp_path / "c.png").is_file()
    res = runner.invoke(app, ["render", str(tmp_path), "--out", str(tmp_path / "d.png")])
    assert res.exit_code == 2 and "not a sequence store" in res.output
    assert not (tmp_path / "d.png").exists()
