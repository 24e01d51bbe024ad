"""The figure tables of the README and the docs/ pages are generated from the benchmarks' JSON by one script: every
page must match it (`--check` covers them all), and the script rewrites only what lies between a block's markers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from bench_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _script():
    return load_script("readme_tables")


def test_readme_tables_match_the_benchmark_json() -> None:
    mod = _script()
    docs = mod.documents()
    assert docs[0] == ROOT / "README.md" and set(docs[1:]) == set((ROOT / "docs").rglob("*.md"))
    names = [m["name"] for path in docs for m in mod.BLOCK.finditer(path.read_text())]
    assert sorted(names) == [
        "demo-report",
        "map-scores",
        "model-facts",
        "network-glance",
        "peers",
        "peers-dilate",
        "peers-long",
        "peers-long-dilate",
        "static-world",
        "threads",
    ]  # each table once, wherever it lives
    assert mod.stale(docs) == [], "stale tables: run python benchmarks/readme_tables.py"


def test_check_covers_every_page(tmp_path: Path) -> None:
    mod = _script()
    (tmp_path / "model-facts.json").write_text((ROOT / "benchmarks" / "results" / "model-facts.json").read_text())
    (tmp_path / "docs" / "topic").mkdir(parents=True)
    block = "<!-- BEGIN table:model-facts -->\nold table\n<!-- END table:model-facts -->\n"
    (tmp_path / "README.md").write_text("# front page, no blocks\n")
    (tmp_path / "docs" / "index.md").write_text(mod.render(block, tmp_path))
    (tmp_path / "docs" / "topic" / "page.md").write_text(block)
    docs = mod.documents(tmp_path)
    assert docs == [tmp_path / "README.md", tmp_path / "docs" / "index.md", tmp_path / "docs" / "topic" / "page.md"]
    assert mod.stale(docs, tmp_path) == [tmp_path / "docs" / "topic" / "page.md"]


def test_check_passes_on_the_repository() -> None:
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "readme_tables.py"), "--check"], check=False)
    assert done.returncode == 0


def test_render_rewrites_only_inside_the_markers(tmp_path: Path) -> None:
    mod = _script()
    facts = {
        "published_width32": {"total": 10, "semantic": 4, "mos": 6, "trainable_semantic_frozen": 6},
        "demo": {"total": 3, "semantic": 1, "mos": 2, "trainable_semantic_frozen": 2, "width": 8, "MB": 1.5,
                 "MiB": 1.43},
    }  # fmt: skip
    (tmp_path / "model-facts.json").write_text(json.dumps(facts))
    doc = "before\n<!-- BEGIN table:model-facts -->\nold table\n<!-- END table:model-facts -->\nafter 3.6 MB\n"
    out = mod.render(doc, tmp_path)
    assert out.startswith("before\n<!-- BEGIN table:model-facts -->\n| network |") and "old table" not in out
    assert out.endswith("<!-- END table:model-facts -->\nafter 3.6 MB\n")
    assert "| demo checkpoint, width 8 | 3 | 1 | 2 | 2 | 1.50 MB (1.43 MiB) |" in out
    assert mod.render(out, tmp_path) == out  # idempotent
    with pytest.raises(SystemExit, match="threads.json"):
        mod.render("<!-- BEGIN table:threads -->\n<!-- END table:threads -->\n", tmp_path)


def test_peers_table_pairs_the_methods_of_each_store(tmp_path: Path) -> None:
    """bench_peers.py's JSON: one line per store with ours / DUFOMap side by side, real data in its own table."""
    mod = _script()
    base = {"data": "sim", "sensor": "vlp32c-beams", "seed": 7, "skew": "on", "poses": "exact", "scans": 30}
    rows = [
        {**base, "method": "geometric", "iou_moving": 0.87, "precision": 0.9, "recall": 0.95, "SA": 99.5, "DA": 90.0,
         "AA": 94.6, "s_per_scan": 0.5},
        {**base, "method": "dufomap", "iou_moving": 0.725, "precision": 0.8, "recall": 0.88, "SA": 99.9, "DA": 71.0,
         "AA": 84.2, "s_per_scan": 0.25},
        {"data": "kitti", "sensor": "hdl64 (KITTI 00, frames 0-5)", "seed": None, "skew": "real", "poses": "dataset",
         "scans": 6, "method": "geometric", "found": 85, "of": 88, "false_positives": 10, "iou_moving": 0.867,
         "s_per_scan": 2.4},
        {"data": "kitti", "sensor": "hdl64 (KITTI 00, frames 0-5)", "seed": None, "skew": "real", "poses": "dataset",
         "scans": 6, "method": "dufomap", "found": 0, "of": 88, "false_positives": 5297, "iou_moving": 0.0,
         "s_per_scan": 1.3},
    ]  # fmt: skip
    params = {"resolution": 0.1, "d_s": 0.2, "d_p": 2, "min_range": 0.2, "max_range": 50.0, "propagate": True,
              "cluster": False}  # fmt: skip
    meta = {"frames": 30, "seeds": [7], "width": 512, "threads": 2, "cores": 2, "dilate": 0.0,
            "dufomap_version": "1.1.1", "dufomap_params": params, "dufomap_overrides": {}, "rows": rows}  # fmt: skip
    (tmp_path / "peers.json").write_text(json.dumps(meta))
    out = mod.render("<!-- BEGIN table:peers -->\n<!-- END table:peers -->\n", tmp_path)
    assert (
        "| vlp32c-beams | rolling, deskewed | 30 | 87.0 / 72.5 | 90.0 / 80.0 | 95.0 / 88.0 | 99.50 / 90.00 / 94.60 "
        "| 99.90 / 71.00 / 84.20 | 0.50 / 0.25 |" in out
    )
    assert (
        "| hdl64 (KITTI 00, frames 0-5) | dataset | 6 | 85 / 0 of 88 | 10 / 5,297 | 86.7 / 0.0 | 2.40 / 1.30 |" in out
    )
    assert "its paper's settings (its Python main.py's): 0.1 m voxels, d_s 0.2, d_p 2, points 0.2-50 m" in out
    meta["dufomap_overrides"] = {"d_p": 1}
    meta["dufomap_defaults"] = params
    (tmp_path / "peers.json").write_text(json.dumps(meta))
    assert "its paper's settings but d_p 1 for 2 (the choice" in mod.render(
        "<!-- BEGIN table:peers -->\n<!-- END table:peers -->\n", tmp_path
    )


def test_static_world_table_shows_each_row_from_its_counts(tmp_path: Path) -> None:
    mod = _script()
    row = {"method": "demo", "data": "simulated, nothing moving: pooled", "sensor": "hdl64-512", "scans": 4,
           "static_points": 2000, "called_moving": 30, "share": 0.015, "parked_car_share": 0.25}  # fmt: skip
    kitti = {**row, "data": "real KITTI 00 frame 0", "scans": 1, "movers_found": 80, "movers": 88}
    d = {"checkpoints": {"demo": "x.pt"}, "seeds": [7], "frames": 2, "command": "cmd", "rows": [row, kitti]}
    (tmp_path / "static-world.json").write_text(json.dumps(d))
    out = mod.render("<!-- BEGIN table:static-world -->\n<!-- END table:static-world -->\n", tmp_path)
    assert (
        "| `demo` (x.pt) | simulated, nothing moving: pooled (4 scans, hdl64-512) | 30 of 2,000 | 1.50 | 25.00 |  |"
        in out
    )
    assert "| real KITTI 00 frame 0, hdl64-512 | 30 of 2,000 | 1.50 | 25.00 | 80 of 88 |" in out


def test_network_glance_reads_three_benchmarks_and_pairs_their_checkpoints(tmp_path: Path) -> None:
    mod = _script()
    c = {"iou_moving": 0.5, "precision": 0.8, "recall": 0.6}
    rep = {"checkpoints": {"new": "a.pt", "compare-0": "b.pt"}, "seeds": [7, 21], "command": "r",
           "rows": [{"sensor": "vlp16-beams", "in_training": False, "new": {**c, "iou_moving": 0.25}, "compare-0": c}],
           "pooled": {"new": c, "compare-0": {**c, "iou_moving": 0.125}}}  # fmt: skip

    def rows(method: str, share: float, kiss: int, kitti: int) -> list[dict]:
        base = {"method": method, "share": share, "parked_car_share": 2 * share, "movers": 88, "movers_found": 80}
        return [{**base, "data": "simulated, nothing moving: pooled"},
                {**base, "data": "real KITTI 00 frame 0 (6 scans, KISS-ICP's poses)", "called_moving": kiss},
                {**base, "data": "real KITTI 00 frame 0 (6 scans, KITTI's poses)", "called_moving": kitti}]  # fmt: skip

    every = rows("demo", 0.001, 86, 1234) + rows("previous", 0.05, 900, 29175) + rows("dufomap", 0.0001, 3, 4)
    sw = {"checkpoints": {"demo": "a.pt", "previous": "b.pt"}, "command": "s", "rows": every}
    line = {"rows": [{"checkpoint": "demo", **c}, {"checkpoint": "previous", **c, "recall": 0.9}], "command": "l"}
    for name, d in (("demo-report", rep), ("static-world", sw), ("setup-line", line)):
        (tmp_path / f"{name}.json").write_text(json.dumps(d))
    out = mod.render("<!-- BEGIN table:network-glance -->\n<!-- END table:network-glance -->\n", tmp_path)
    assert "| demo SG-MOS checkpoint | shipped (`a.pt`) | replaced (`b.pt`) |" in out
    assert "beam tables pooled: moving IoU / precision / recall % | 50.0 / 80.0 / 60.0 | 12.5 / 80.0 / 60.0 |" in out
    assert "| per sensor, moving IoU % | vlp16 (held out) 25.0 | vlp16 (held out) 50.0 |" in out
    assert "IoU / P / R % | 50.0 / 80.0 / 60.0 | 50.0 / 80.0 / 90.0 |" in out
    assert "parked-car points %) | 0.10 (0.20) | 5.00 (10.00) |" in out
    assert "KITTI's poses | 80 of 88; 86 / 1,234 | 80 of 88; 900 / 29,175 |" in out
    assert "DUFOMap 0.01 % (parked cars 0.02 %) and 3 / 4 (80 / 80 of 88 movers found)." in out
    (tmp_path / "setup-line.json").write_text(json.dumps({**line, "rows": line["rows"][:1]}))
    with pytest.raises(SystemExit, match="different checkpoints"):
        mod.render("<!-- BEGIN table:network-glance -->\n<!-- END table:network-glance -->\n", tmp_path)
