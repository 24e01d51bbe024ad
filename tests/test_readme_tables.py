"""README figure tables are generated from the benchmarks' JSON by one script: the README must match it, and the
script rewrites only what lies between a block's markers."""

from __future__ import annotations

import importlib.util
import json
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
    text = (ROOT / "README.md").read_text()
    assert {m["name"] for m in mod.BLOCK.finditer(text)} == {"map-scores", "threads", "model-facts"}
    assert mod.render(text) == text, "stale README tables: run python benchmarks/readme_tables.py"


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
