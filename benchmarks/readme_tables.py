"""The documentation's figure tables, generated from the benchmarks' JSON output so that they cannot go stale.

Each generated block sits between ``<!-- BEGIN table:NAME -->`` and ``<!-- END table:NAME -->`` in README.md or any
page under docs/, and is rendered from ``benchmarks/results/NAME.json`` (written by the benchmark named in the
block's footer). This script is the one place that formats those tables: rerun the benchmark, then

    python benchmarks/readme_tables.py            # rewrite the blocks in README.md and docs/**/*.md
    python benchmarks/readme_tables.py --check    # exit 1 when any of them differs from the JSON (tests use this)
    python benchmarks/readme_tables.py FILE.md    # only these files
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
BLOCK = re.compile(r"(<!-- BEGIN table:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END table:(?P=name) -->)", re.S)


def _map_scores(d: dict[str, Any]) -> str:
    lines = [
        "| labels | voxel | options | SA % | DA % (5 cm rule) | AA % | DA_nn % | ghost map points |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    names = {"ground-truth": "ground truth", "predictions": "geometric predictions"}
    for r in d["rows"]:
        opts = " ".join(f"`--{k} {v}`" for k, v in r["options"].items())
        voxel = "raw (0)" if not r["voxel"] else f"{r['voxel']:g}"
        lines.append(
            f"| {names.get(r['labels'], r['labels'])} | {voxel} | {opts} | {r['SA']:.2f} | {r['DA']:.2f} | "
            f"{r['AA']:.2f} | {r['DA_nn']:.2f} | {r['ghost_map_points']:,} |"
        )
    cmd = f"python benchmarks/bench_map.py --store /tmp/map-scores-store --scores {d['frames']} --json-out ..."
    return "\n".join(lines) + f"\n\n{d['frames']} scans, seed {d['seed']}, {d['sensor']}; `{cmd}`.\n"


def _threads(d: dict[str, Any]) -> str:
    by: dict[int, list[dict[str, Any]]] = {}
    for r in d["rows"]:
        by.setdefault(r["threads"], []).append(r)
    lines = [
        "| `--threads` | command seconds (each run) | scans/s reported | 1-min load before each run |",
        "|---|---|---|---|",
    ]
    for n, rows in by.items():
        name = f"{n}" if n else "0 (torch's default: one per core)"
        secs = " / ".join(f"{r['command_s']:.1f}" for r in rows)
        rates = " / ".join("-" if r["scans_per_s"] is None else f"{r['scans_per_s']:.1f}" for r in rows)
        loads = " / ".join(f"{r['load_1min']:.1f}" for r in rows)
        lines.append(f"| {name} | {secs} | {rates} | {loads} |")
    scans, cores = d["rows"][0]["scans"], d["rows"][0]["cores"]
    return (
        "\n".join(lines)
        + f"\n\n`segment --model demo` on {scans} simulated scans (seed 21, 64 x 512), {cores} cores shared with other "
        "jobs; `python benchmarks/bench_threads.py --json-out benchmarks/results/threads.json`.\n"
    )


def _model_facts(d: dict[str, Any]) -> str:
    p, m = d["published_width32"], d["demo"]
    lines = [
        "| network | parameters | semantic module | MOS module | trainable with the semantic module frozen | file |",
        "|---|---:|---:|---:|---:|---|",
        f"| published, width 32 | {p['total']:,} | {p['semantic']:,} | {p['mos']:,} | "
        f"{p['trainable_semantic_frozen']:,} | |",
        f"| demo checkpoint, width {m['width']} | {m['total']:,} | {m['semantic']:,} | {m['mos']:,} | "
        f"{m['trainable_semantic_frozen']:,} | {m['MB']:.2f} MB ({m['MiB']:.2f} MiB) |",
    ]
    return "\n".join(lines) + "\n\n`python benchmarks/model_facts.py --json-out benchmarks/results/model-facts.json`.\n"


SHUTTER = {"off": "off", "on": "rolling, deskewed", "raw": "rolling, stored skewed"}


def _peers(d: dict[str, Any]) -> str:
    """bench_peers.py: the geometric method beside DUFOMap on the same stores, one line per store."""
    by: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = {}
    for r in d["rows"]:
        by.setdefault((r["data"], r["sensor"], r["seed"], r["skew"], r["poses"]), {})[r["method"]] = r

    def pair(a: dict[str, Any], b: dict[str, Any], key: str, fmt: str = "{:.1f}", scale: float = 100.0) -> str:
        return " / ".join("-" if x.get(key) is None else fmt.format(scale * x[key]) for x in (a, b))

    def triple(r: dict[str, Any]) -> str:
        return "-" if "AA" not in r else f"{r['SA']:.2f} / {r['DA']:.2f} / {r['AA']:.2f}"

    sim = [
        "| sensor | rolling shutter | scans | moving IoU % ours / DUFOMap | precision % | recall % "
        "| map SA / DA / AA ours | map SA / DA / AA DUFOMap | s/scan ours / DUFOMap |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    real = [
        "| real data | poses | scans | frame 0: movers found ours / DUFOMap | false positives | moving IoU % "
        "| s/scan ours / DUFOMap |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for (data, sensor, _seed, skew, poses), m in by.items():
        g, u = m["geometric"], m["dufomap"]
        secs = pair(g, u, "s_per_scan", "{:.2f}", 1.0)
        if data == "kitti":
            real.append(
                f"| {sensor} | {poses} | {g['scans']} | {g['found']} / {u['found']} of {g['of']} | "
                f"{g['false_positives']:,} / {u['false_positives']:,} | {pair(g, u, 'iou_moving')} | {secs} |"
            )
        else:
            sim.append(
                f"| {sensor} | {SHUTTER.get(skew, skew)} | {g['scans']} | {pair(g, u, 'iou_moving')} | "
                f"{pair(g, u, 'precision')} | {pair(g, u, 'recall')} | {triple(g)} | {triple(u)} | {secs} |"
            )
    p = d["dufomap_params"]
    seeds = ", ".join(str(s) for s in d["seeds"])
    scans = "scans as in the table" if isinstance(d["frames"], list) else f"{d['frames']} scans"
    dilate = f" (nor within {d['dilate']:g} m of one)" if d["dilate"] else ""
    if d.get("dilate_world"):
        dilate += f" (nor within {d['dilate_world']:g} m of a point labelled moving in any scan)"
    changed = d.get("dufomap_overrides") or {}
    which = "its paper's settings (its Python main.py's)"
    if changed:
        swaps = ", ".join(f"{k} {v:g} for {d['dufomap_defaults'][k]:g}" for k, v in changed.items())
        which = f"its paper's settings but {swaps} (the choice is explained beside the table)"
    commands = [d.get("command", "python benchmarks/bench_peers.py"), *d.get("appended", [])]
    foot = (
        f"Simulated drives: seed {seeds} (no setting of either method was chosen on it), {scans}, exact "
        f"poses; ours on uniform images {d['width']} columns wide. Both methods on {d['threads']} threads "
        f"({d['cores']} cores shared with other jobs, so seconds are indicative). DUFOMap {d['dufomap_version']} "
        f"with {which}: {p['resolution']:g} m voxels, d_s {p['d_s']:g}, d_p {p['d_p']}, points "
        f"{p['min_range']:g}-{p['max_range']:g} m integrated, propagation {'on' if p['propagate'] else 'off'}, "
        f"clustering {'on' if p['cluster'] else 'off'}. Maps: every point not labelled moving{dilate}"
        ", raw resolution, scored by the benchmark's rule (a GT point is kept when the map has a point within 0.05 m). "
        + " then ".join(f"`{c}`" for c in commands)
        + "."
    )
    out = "\n".join(sim) + "\n"
    if len(real) > 2:
        out += "\n" + "\n".join(real) + "\n"
    return out + "\n" + foot + "\n"


def _static_world(d: dict[str, Any]) -> str:
    lines = [
        "| method | data | static points called moving | share % | parked-car points called moving % | movers found |",
        "|---|---|---:|---:|---:|---:|",
    ]
    names = {k: f"`{k}` ({v})" for k, v in d["checkpoints"].items()} | {"geometric": "geometric (default)"}
    names["dufomap"] = f"DUFOMap (peer, d_p {d.get('dufomap_dp')})"
    for r in d["rows"]:
        found = f"{r['movers_found']} of {r['movers']}" if "movers" in r else ""
        where = f", {r['sensor']}" if "movers" in r else f" ({r['scans']} scans, {r['sensor']})"
        lines.append(
            f"| {names.get(r['method'], r['method'])} | {r['data']}{where} | "
            f"{r['called_moving']:,} of {r['static_points']:,} | {100 * r['share']:.2f} | "
            f"{100 * r['parked_car_share']:.2f} | {found} |"
        )
    seeds = ", ".join(map(str, d["seeds"]))
    return (
        "\n".join(lines)
        + f"\n\nSimulated: towns of seeds {seeds} (used for no training or tuning), {d['frames']} scans each, every "
        f"actor frozen (`simulate --actors frozen`), projected into 64 x 512. `{d['command']}`.\n"
    )


def _demo_report(d: dict[str, Any]) -> str:
    labels = list(d["checkpoints"])
    seeds = " + ".join(map(str, d["seeds"]))
    head = f"| fired sensor, held-out seeds {seeds} ({d['frames']} scans each) | "
    head += " | ".join(f"`{lb}` ({d['checkpoints'][lb]}) IoU / P / R %" for lb in labels) + " |"
    lines = [head, "|---|" + "---|" * len(labels)]
    for r in d["rows"]:
        cells = []
        for lb in labels:
            c = r[lb]
            cell = " / ".join(f"{100 * c[k]:.1f}" for k in ("iou_moving", "precision", "recall"))
            per = c.get("iou_moving_per_seed", {})
            if per:
                cell += " (" + ", ".join(f"seed {s}: {100 * v:.1f}" for s, v in per.items()) + ")"
            cells.append(cell)
        name = r["sensor"] + ("" if r["in_training"] else " (sensor held out)")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if "pooled" in d:  # every sensor's points together (reports written before it lack the row)
        cells = [" / ".join(f"{100 * d['pooled'][lb][k]:.1f}" for k in ("iou_moving", "precision", "recall"))
                 for lb in labels]  # fmt: skip
        lines.append("| **all sensors, pooled** | " + " | ".join(cells) + " |")
    return "\n".join(lines) + f"\n\n`{d['command']}`\n"


def _network_glance(d: dict[str, Any]) -> str:
    """The README's network rows, from three benchmarks' JSON (``d``: name -> JSON): the held-out report, the
    static-world check and the set-up line, the shipped checkpoint (each JSON's first) beside the one it replaced."""
    rep, sw, line = d["demo-report"], d["static-world"], d["setup-line"]
    labels, sw_names, line_rows = list(rep["checkpoints"]), list(sw["checkpoints"]), line["rows"]
    if not (len(labels) == len(sw_names) == len(line_rows) >= 1):
        raise SystemExit("block table:network-glance: its three JSON files report different checkpoints")

    def pct(c: dict[str, Any]) -> str:
        return " / ".join(f"{100 * c[k]:.1f}" for k in ("iou_moving", "precision", "recall"))

    def static(method: str) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
        """(pooled simulated row, KITTI with KISS-ICP's poses, KITTI with KITTI's poses) of ``method``."""
        rows = [r for r in sw["rows"] if r["method"] == method]
        pooled = next(r for r in rows if "pooled" in r["data"])
        kiss = next(r for r in rows if "KISS-ICP" in r["data"])
        kitti = next(r for r in rows if "KITTI's poses" in r["data"])
        return pooled, kiss, kitti

    def sensors(lb: str) -> str:
        return ", ".join(
            f"{r['sensor'].removesuffix('-beams')}{'' if r['in_training'] else ' (held out)'} "
            f"{100 * r[lb]['iou_moving']:.1f}"
            for r in rep["rows"]
        )

    def world(m: str) -> str:
        p = static(m)[0]
        return f"{100 * p['share']:.2f} ({100 * p['parked_car_share']:.2f})"

    def kitti(m: str) -> str:
        _, k, t = static(m)
        return f"{k['movers_found']} of {k['movers']}; {k['called_moving']:,} / {t['called_moving']:,}"

    names = [f"{'shipped' if i == 0 else 'replaced'} (`{rep['checkpoints'][lb]}`)" for i, lb in enumerate(labels)]
    pooled = " | ".join(pct(rep["pooled"][lb]) for lb in labels)
    lines = [
        "| demo SG-MOS checkpoint | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(labels),
        f"| held-out towns (seeds {' + '.join(map(str, rep['seeds']))}), {len(rep['rows'])} beam tables pooled: "
        f"moving IoU / precision / recall % | {pooled} |",
        "| per sensor, moving IoU % | " + " | ".join(sensors(lb) for lb in labels) + " |",
        "| the set-up line's log (`run --model`), IoU / P / R % | " + " | ".join(pct(r) for r in line_rows) + " |",
        "| static world (nothing moves), pooled: points called moving % (of parked-car points %) | "
        + " | ".join(world(m) for m in sw_names)
        + " |",
        "| real KITTI 00 frame 0: movers found; static points called moving with KISS-ICP's / KITTI's poses | "
        + " | ".join(kitti(m) for m in sw_names)
        + " |",
    ]
    peers = []
    for m, name in (("geometric", "the geometric method"), ("dufomap", "DUFOMap")):
        if any(r["method"] == m for r in sw["rows"]):
            p, k, t = static(m)
            peers.append(
                f"{name} {100 * p['share']:.2f} % (parked cars {100 * p['parked_car_share']:.2f} %) and "
                f"{k['called_moving']:,} / {t['called_moving']:,} ({k['movers_found']} / {t['movers_found']} of "
                f"{k['movers']} movers found)"
            )
    foot = ("\n\nThe static world and KITTI, same stores, same run: " + "; ".join(peers) + ".") if peers else ""
    return "\n".join(lines) + foot + f"\n\n`{rep['command']}`; `{sw['command']}`; `{line['command']}`\n"


# a block drawn from several benchmarks' JSON: block name -> the JSON names its renderer reads (as a dict)
SOURCES: dict[str, tuple[str, ...]] = {"network-glance": ("demo-report", "static-world", "setup-line")}

RENDERERS: dict[str, Callable[[dict[str, Any]], str]] = {
    "network-glance": _network_glance,
    "demo-report": _demo_report,
    "static-world": _static_world,
    "peers": _peers,
    "peers-dilate": _peers,
    "peers-long": _peers,
    "peers-long-dilate": _peers,
    "map-scores": _map_scores,
    "threads": _threads,
    "model-facts": _model_facts,
}


def render(text: str, results: Path = RESULTS) -> str:
    """``text`` with every generated block rewritten from its JSON; unknown names and missing JSON are errors."""

    def one(m: re.Match[str]) -> str:
        name = m["name"]
        if name not in RENDERERS:
            raise SystemExit(f"block table:{name}: no renderer in benchmarks/readme_tables.py")
        loaded = {}
        for src in SOURCES.get(name, (name,)):
            path = results / f"{src}.json"
            if not path.is_file():
                raise SystemExit(f"block table:{name}: {path} not found; run its benchmark with --json-out")
            loaded[src] = json.loads(path.read_text())
        body = RENDERERS[name](loaded if name in SOURCES else loaded[name])
        return f"{m.group(1)}{body}{m.group(4)}"

    return BLOCK.sub(one, text)


def documents(root: Path = ROOT) -> list[Path]:
    """The files whose generated blocks this script keeps: README.md and every Markdown page under docs/."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def stale(paths: list[Path], results: Path = RESULTS) -> list[Path]:
    """Those of ``paths`` whose generated blocks differ from what the JSON in ``results`` renders."""
    return [path for path in paths if render(path.read_text(), results) != path.read_text()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="*", type=Path, help="Markdown files (default: README.md and docs/**/*.md)")
    ap.add_argument("--check", action="store_true", help="only check; exit 1 when any file is stale")
    a = ap.parse_args()
    paths = a.files or documents()
    if a.check:
        old = stale(paths)
        for path in old:
            print(f"{path}: generated tables are stale; run python benchmarks/readme_tables.py", file=sys.stderr)
        sys.exit(1 if old else 0)
    for path in paths:
        old_text = path.read_text()
        new = render(old_text)
        if new != old_text:
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text(new)
            tmp.replace(path)
        if blocks := len(BLOCK.findall(new)):
            print(f"{path}: {blocks} generated blocks", file=sys.stderr)


if __name__ == "__main__":
    main()
