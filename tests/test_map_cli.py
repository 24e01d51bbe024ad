"""build-map / evaluate-map on the command line: JSON output, and bad input gives one line and no map."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from map_fixtures import make_store, write_noisy_predictions
from typer.testing import CliRunner

from sgmos_tools.cli.main import app

runner = CliRunner()


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory):
    return make_store(tmp_path_factory.mktemp("mapcli") / "store", 6)


def one_line_error(r, *words: str) -> None:
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    assert "Traceback" not in r.output
    for w in words:
        assert w in r.output, r.output


def test_build_then_evaluate_as_json(store, tmp_path: Path) -> None:
    out = tmp_path / "map.ply"
    r = runner.invoke(
        app,
        [
            *("build-map", str(store.root), "--drop-moving", "--labels", "ground-truth", "--voxel", "0"),
            *("--out", str(out), "--dynamic-out", str(tmp_path / "removed.pcd")),
            *("--preview", str(tmp_path / "map.png"), "--json"),
        ],
    )
    assert r.exit_code == 0, r.output
    built = json.loads(r.stdout)
    assert built["out"] == str(out) and built["map_points"] > 0 and built["removed_points"] > 0
    assert (tmp_path / "removed.pcd").is_file() and (tmp_path / "map.png").is_file()
    r = runner.invoke(app, ["evaluate-map", str(out), "--gt", str(store.root), "--json"])
    assert r.exit_code == 0, r.output
    e = json.loads(r.stdout)
    assert e["DA"] == 100.0 and e["SA"] == 100.0 and e["map_points"] == built["map_points"]
    r = runner.invoke(app, ["evaluate-map", str(out), "--gt", str(store.root)])  # the table
    assert r.exit_code == 0 and "SA" in r.output and "100.00 %" in r.output


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--labels", "predictions"], ["predictions", "segment"]),  # the store has none yet
        (["--labels", "nonsense"], ["--labels", "nonsense"]),
        (["--labels", "ground-truth", "--frames", "4:2"], ["--frames"]),
        (["--labels", "ground-truth", "--frames", "a:b"], ["--frames"]),
        (["--labels", "ground-truth", "--frames", "50:60"], ["--frames"]),
        (["--labels", "ground-truth", "--voxel", "-1"], ["--voxel"]),
        (["--labels", "ground-truth", "--vote", "1.5"], ["--vote"]),
        (["--labels", "ground-truth", "--dilate-world", "-0.1"], ["--dilate-world", "negative"]),
        (["--labels", "ground-truth", "--min-range", "10", "--max-range", "5"], ["--max-range"]),
    ],
)
def test_bad_input_gives_one_line_and_no_map(store, tmp_path: Path, args: list[str], words: list[str]) -> None:
    out = tmp_path / "map.pcd"
    r = runner.invoke(app, ["build-map", str(store.root), "--drop-moving", "--out", str(out), *args])
    one_line_error(r, *words)
    assert list(tmp_path.iterdir()) == []  # no map, no metadata, no temporary file


def test_missing_prediction_file_is_named_and_old_map_survives(store, tmp_path: Path) -> None:
    pred = write_noisy_predictions(store, tmp_path / "pred")
    (pred / f"{store.names[3]}.label").unlink()
    out = tmp_path / "map.pcd"
    out.write_bytes(b"previous map")
    r = runner.invoke(app, ["build-map", str(store.root), "--drop-moving", "--labels", str(pred), "--out", str(out)])
    one_line_error(r, f"{store.names[3]}.label", "not found")
    assert out.read_bytes() == b"previous map"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.pcd", "pred"]


def test_bad_output_and_store_paths(store, tmp_path: Path) -> None:
    r = runner.invoke(app, ["build-map", str(store.root), "--out", str(tmp_path / "map.txt")])
    one_line_error(r, ".pcd or .ply")
    r = runner.invoke(app, ["build-map", str(tmp_path / "nowhere"), "--out", str(tmp_path / "m.pcd")])
    one_line_error(r, "not a sequence store")
    r = runner.invoke(app, ["evaluate-map", str(tmp_path / "missing.pcd"), "--gt", str(store.root)])
    one_line_error(r, "map file not found")
    bad = tmp_path / "bad.pcd"
    bad.write_text("not a point cloud")
    r = runner.invoke(app, ["evaluate-map", str(bad), "--gt", str(store.root)])
    one_line_error(r, "bad.pcd")
