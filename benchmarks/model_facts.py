"""Facts about the networks the README quotes: parameter counts (all, and trainable with the semantic module
frozen, as `train --stage mos` trains) for the published width 32 and the packaged demo checkpoint, and the demo
file's size. Counted from the code and the file, so the README cannot drift from them.

    python benchmarks/model_facts.py --json-out benchmarks/results/model-facts.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def counts(model) -> dict[str, int]:
    """Parameters of the whole network, of each module, and those left trainable (semantic module frozen)."""
    total = sum(p.numel() for p in model.parameters())
    return {
        "total": total,
        "semantic": sum(p.numel() for p in model.semantic.parameters()),
        "mos": sum(p.numel() for p in model.mos.parameters()),
        "trainable_semantic_frozen": sum(p.numel() for p in model.parameters() if p.requires_grad),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json-out", type=Path)
    a = ap.parse_args()
    from sgmos_tools.models.checkpoint import load_checkpoint
    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.training.demo import demo_checkpoint

    published = SGMOS(get_sensor("hdl64"), n_scans=2, width=32)
    demo_path = demo_checkpoint()
    demo, _ = load_checkpoint(demo_path)
    size = demo_path.stat().st_size
    facts = {
        "benchmark": "model-facts",
        "published_width32": counts(published),
        "demo": {
            **counts(demo),
            "file": demo_path.name,
            "bytes": size,
            "MB": round(size / 1e6, 2),
            "MiB": round(size / 2**20, 2),
            "width": int(demo.config()["width"]),
        },
    }
    print(json.dumps(facts, indent=1))
    if a.json_out:
        a.json_out.write_text(json.dumps(facts, indent=1) + "\n")


if __name__ == "__main__":
    main()
