"""The figure tables of the README and the docs/ pages are generated from the benchmarks' JSON by one script: every
page must match it (`--check` covers them all), and the script rewrites only what lies between a block's markers."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "benchmarks" / "readme_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_tables_match_the_benchmark_json() -> None:
    mod = _script()
    docs = mod.documents()
    assert docs[0] == ROOT / "README.md" and set(docs[1:]) == set((ROOT / "docs").rglob("*.md"))
    names = [m["name"] for path in docs for m in mod.BLOCK.finditer(path.read_text())]
    assert sorted(names) == ["map-scores", "model-facts", "threads"]  # each table once, wherever it lives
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
