"""The peer in our benchmarks: DUFOMap and the geometric method on the same stores, in one run.

Every store is labelled by both methods from the same points (deskewed when the store is) and poses:

- simulated drives for every beam-table sensor (``*-beams``, projected uniform at ``--width`` columns for the
  geometric method; DUFOMap reads the points), seeds nothing was tuned on (``--seeds``, default 7), rolling shutter
  ``off`` (one pose per scan, KITTI layout), ``on`` (an MCAP log with per-point times and the exact poses on /pose:
  deskewed before anything reads it) and ``raw`` (the same log stored skewed, as from a driver without point times);
- the six real KITTI 00 scans of the shared test data (frame 0 labelled) with KITTI's poses (``--kitti-poses``).

Per store and method: moving IoU / precision / recall over all scans (KITTI: frame 0, movers found of 88 and false
positives), the raw-resolution map without the points each labels moving scored by the benchmark's rule (a GT
point kept when the map has a point within 0.05 m; SA / DA / AA), and segment seconds per scan with both methods on
``--threads`` threads (numba's for ours, DUFOMap's num_threads). DUFOMap runs with its paper's settings (0.1 m,
d_s 0.2, d_p 2, points 0.2-50 m integrated, propagation on, clustering off) unless ``--dufomap KEY=VALUE``.
Writes ``--json-out`` (benchmarks/results/peers.json), which ``benchmarks/readme_tables.py`` renders as the
``peers`` table.

    python benchmarks/bench_peers.py --frames 30 --json-out benchmarks/results/peers.json
    python benchmarks/bench_peers.py --sensors hdl64e-beams --skews off --frames 12 --no-kitti     # a quick look

``--append`` adds rows to an existing ``--json-out`` written with the same settings; only seeds and ``--frames`` may
differ (longer drives for some sensors: each row records its scans).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from bench_geometric import map_scores, score

from sgmos_tools import get_sensor
from sgmos_tools.labels import MOS_MOVING, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.pipelines.segment_dufomap import segment_dufomap
from sgmos_tools.pipelines.segment_geometric import segment_geometric
from sgmos_tools.sensors.presets import PRESETS
from sgmos_tools.store import SequenceStore
from sgmos_tools.store.predictions import read_prediction

REPO = Path(__file__).resolve().parents[1]
SENSORS = sorted(name for name in PRESETS if name.endswith("-beams"))
METHODS = ("geometric", "dufomap")


def parse_sets(items: list[str]) -> dict[str, Any]:
    """KEY=VALUE overrides of DufomapParams (numbers, true/false)."""
    out: dict[str, Any] = {}
    for item in items:
        key, _, value = item.partition("=")
        low = value.lower()
        out[key] = low == "true" if low in ("true", "false") else int(value) if value.isdigit() else float(value)
    return out


def simulated_store(work: Path, name: str, seed: int, frames: int, skew: str, width: int) -> SequenceStore:
    """Simulate once (kept under ``work``) and preprocess afresh with the exact poses."""
    from sgmos_tools.sim.writer import write_sequence

    mcap = skew != "off"
    raw = work / f"sim-{name}-{seed}-{frames}-{'mcap' if mcap else 'kitti'}"
    done = raw / ".written"
    if not done.is_file():  # the MCAP log is rewritten whole by every call: write it once
        write_sequence(raw, frames=frames, sensor=name, seed=seed, sweep_motion=mcap, fmt="mcap" if mcap else "kitti")
        done.write_text("ok\n")
    src = raw / "sim.mcap" if mcap else raw / "sequences" / "00"
    sensor = get_sensor(name).with_projection("uniform").with_resolution(W=width)
    kw: dict[str, Any] = {"poses_topic": "/pose"} if mcap else {"poses": "dataset"}
    out = work / f"store-{name}-{seed}-{frames}-{skew}-{width}"
    # force: the log's own sensor at another width (declared 64 x 2080, used 64 x 512) is refused otherwise
    (res,) = preprocess_input(src, out, sensor=sensor, workers=1, force=True, deskew="off" if skew == "raw" else "auto",
                              **kw)  # fmt: skip
    return res.store


def label(store: SequenceStore, method: str, threads: int, dufomap: dict[str, Any]) -> tuple[Path, float]:
    """Label every scan afresh with ``method`` into STORE/predictions-METHOD; (folder, seconds per scan)."""
    out = store.root / f"predictions-{method}"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    if method == "dufomap":
        segment_dufomap(store, out, threads=threads, **dufomap)
    else:
        segment_geometric(store, out)
    return out, (time.perf_counter() - t0) / len(store)


def kitti_frame0(store: SequenceStore, pred: Path, raw_label: np.ndarray) -> dict[str, Any]:
    """Frame 0 of the real KITTI scans: movers found, false positives, IoU / precision / recall."""
    gt = to_mos(raw_label) == MOS_MOVING
    moving = read_prediction(pred, store.names[0], expected=store.num_points(0)) == 251
    tp, fp, fn = (int(np.count_nonzero(m)) for m in (moving & gt, moving & ~gt, ~moving & gt))
    return {"found": tp, "of": int(gt.sum()), "false_positives": fp, "iou_moving": tp / max(tp + fp + fn, 1),
            "precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1)}  # fmt: skip


def command(a: argparse.Namespace) -> str:
    """The command line that reproduces these rows (without the work folder; the JSON to the usual place)."""
    parts = ["python benchmarks/bench_peers.py", f"--frames {a.frames}", "--seeds " + " ".join(map(str, a.seeds)),
             "--skews " + " ".join(a.skews), f"--threads {a.threads}"]  # fmt: skip
    if a.sensors != SENSORS:
        parts.append("--sensors " + " ".join(a.sensors))
    if a.dufomap:
        parts.append("--dufomap " + " ".join(a.dufomap))
    if a.dilate:
        parts.append(f"--dilate {a.dilate:g}")
    if a.dilate_world:
        parts.append(f"--dilate-world {a.dilate_world:g}")
    parts.append("--no-kitti" if a.no_kitti else "--kitti-poses " + " ".join(a.kitti_poses))
    return " ".join([*parts, "--json-out benchmarks/results/peers.json"])


def warm_up(store: SequenceStore) -> None:
    """Load the geometric method's compiled kernels (numba's disk cache) before anything is timed."""
    from sgmos_tools.detect import GeometricDetector, GeometricParams

    GeometricDetector(store, GeometricParams()).detect(0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensors", nargs="+", default=SENSORS)
    ap.add_argument("--seeds", type=int, nargs="+", default=[7])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--skews", nargs="+", choices=["off", "on", "raw"], default=["off", "on"])
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--threads", type=int, default=len(os.sched_getaffinity(0)), help="for both methods")
    ap.add_argument("--dufomap", nargs="*", default=[], help="DufomapParams overrides KEY=VALUE (default: paper)")
    ap.add_argument("--dilate", type=float, default=0.0, help="build-map --dilate, for both methods' maps")
    ap.add_argument("--dilate-world", type=float, default=0.0, help="build-map --dilate-world, for both methods' maps")
    ap.add_argument("--no-map", action="store_true")
    ap.add_argument("--no-kitti", action="store_true")
    ap.add_argument("--kitti-poses", nargs="+", default=["dataset"])
    data = Path(os.environ.get("SGMOS_TEST_DATA", REPO.parent / "shared" / "data"))
    ap.add_argument("--data", type=Path, default=data, help="the shared test data (real KITTI scans)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/sgmos-bench-peers"))
    ap.add_argument("--json-out", type=Path)
    ap.add_argument("--append", action="store_true", help="keep the rows already in --json-out (same settings)")
    a = ap.parse_args()
    import numba

    from sgmos_tools.io.kitti import read_label
    from sgmos_tools.peers import DufomapParams, dufomap_version

    numba.set_num_threads(a.threads)  # the geometric method runs one scan per numba thread
    dufo = parse_sets(a.dufomap)
    rows: list[dict[str, Any]] = []
    warmed = False

    meta = {"benchmark": "peers", "frames": a.frames, "seeds": a.seeds, "width": a.width, "threads": a.threads,
            "dilate": a.dilate, "dilate_world": a.dilate_world, "dufomap_version": dufomap_version(),
            "cores": len(os.sched_getaffinity(0)),
            "dufomap_params": DufomapParams.from_kwargs(**dufo).to_dict(), "dufomap_overrides": dufo,
            "dufomap_defaults": DufomapParams().to_dict(), "command": command(a)}  # fmt: skip

    if a.append and a.json_out is not None and a.json_out.is_file():
        old = json.loads(a.json_out.read_text())
        differ = [k for k in meta if k not in ("seeds", "frames", "command") and old.get(k) != meta[k]]
        if differ:
            raise SystemExit(f"--append: {a.json_out} was written with other {', '.join(differ)}")
        rows.extend(old["rows"])
        meta["seeds"] = sorted(set(old["seeds"]) | set(a.seeds))
        frames = sorted({*(old["frames"] if isinstance(old["frames"], list) else [old["frames"]]), a.frames})
        meta["frames"] = frames[0] if len(frames) == 1 else frames  # each row says its own scans
        meta["appended"] = [*old.get("appended", []), meta["command"] + " --append"]
        meta["command"] = old["command"]

    def emit(row: dict[str, Any]) -> None:
        """Print a row and rewrite the JSON with every row so far (a long run stopped early keeps its rows)."""
        rows.append(row)
        print(json.dumps(row), flush=True)
        if a.json_out is not None:
            tmp = a.json_out.with_name(f".{a.json_out.name}.tmp")
            tmp.write_text(json.dumps({**meta, "rows": rows}, indent=1) + "\n")
            tmp.replace(a.json_out)

    for name in a.sensors:
        for seed in a.seeds:
            for skew in a.skews:
                t0 = time.perf_counter()
                store = simulated_store(a.work, name, seed, a.frames, skew, a.width)
                prep_s = time.perf_counter() - t0
                if not warmed:
                    warm_up(store)
                    warmed = True
                for method in METHODS:
                    pred, s_per_scan = label(store, method, a.threads, dufo)
                    row = {"data": "sim", "sensor": name, "seed": seed, "skew": skew, "poses": "exact",
                           "scans": len(store), "deskewed": store.manifest.get("deskew", {}).get("scans", 0),
                           "method": method, "s_per_scan": round(s_per_scan, 3), "prep_s": round(prep_s, 1),
                           **score(store, pred)}  # fmt: skip
                    if not a.no_map:
                        tag = f"{name}-{seed}-{skew}-{method}"
                        row.update(map_scores(store, a.work, tag, labels=str(pred), dilate=a.dilate,
                                              dilate_world=a.dilate_world))  # fmt: skip
                    emit(row)
    if not a.no_kitti:
        seq = a.data / "semantickitti-00-real" / "sequences" / "00"
        raw_label = read_label(seq / "labels" / "000000.label")
        for poses in a.kitti_poses:
            (res,) = preprocess_input(seq, a.work / f"kitti-{poses}", sensor="hdl64", poses=poses, workers=1)
            store = res.store
            for method in METHODS:
                pred, s_per_scan = label(store, method, a.threads, dufo)
                emit({"data": "kitti", "sensor": "hdl64 (KITTI 00, frames 0-5)", "seed": None, "skew": "real",
                      "poses": poses, "scans": len(store), "method": method, "s_per_scan": round(s_per_scan, 3),
                      **kitti_frame0(store, pred, raw_label)})  # fmt: skip
    print()
    print(render_rows({"rows": rows, "threads": a.threads}))


def render_rows(d: dict[str, Any]) -> str:
    """The comparison as markdown (the README's renderer lives in readme_tables.py; this is the console's)."""
    lines = ["| data | sensor | skew | poses | method | IoU % | P % | R % | SA / DA / AA | s/scan |", "|---" * 10 + "|"]
    for r in d["rows"]:
        mp = f"{r['SA']:.2f} / {r['DA']:.2f} / {r['AA']:.2f}" if "AA" in r else "-"
        lines.append(f"| {r['data']} | {r['sensor']} | {r['skew']} | {r['poses']} | {r['method']} | "
                     f"{100 * r['iou_moving']:.1f} | {100 * r['precision']:.1f} | {100 * r['recall']:.1f} | {mp} | "
                     f"{r['s_per_scan']:.2f} |")  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    main()
