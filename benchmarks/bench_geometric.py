"""Moving IoU and map scores of the geometric (model-free) detector on simulated sequences.

Tuning and reporting are kept apart: tune with ``--seeds 0 1 --grid``, report with ``--seeds 7`` (a sequence no
setting was chosen on). Prints one JSON line per (seed, poses, setting) and a markdown table.

    python benchmarks/bench_geometric.py --seeds 0 1 --grid
    python benchmarks/bench_geometric.py --seeds 7 --map --poses dataset kiss-icp
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.evaluation.mos import ConfusionMOS
from sgmos_tools.labels import MOS_MOVING, MOS_STATIC, MOVABLE_RAW, semantic_of, to_mos
from sgmos_tools.pipelines.segment_geometric import segment_geometric
from sgmos_tools.store import SequenceStore

# the tuning grid (seeds 0-1): each setting overrides the defaults
GRID = [
    {"grow_max_hits": 3, "vote_from": (1, 5)},
    {"grow_max_hits": 10, "vote_from": (1, 5)},
    {"grow_max_hits": 0, "vote_from": (1, 5)},  # 0: growing is never blocked by hits
    {"grow_max_hits": 0, "vote_from": (1, 5), "window_cols": 2},
    {"grow_max_hits": 0, "vote_from": (1, 3)},
    {"grow_max_hits": 0, "vote_from": (1, 5, 10)},
    # second round, around the best of the first
    {"grow_max_hits": 6, "vote_from": (1, 5)},
    {"grow_max_hits": 10, "vote_from": (1, 5), "window_cols": 2},
    {"grow_max_hits": 10, "vote_from": (1, 5), "tau_rel": 0.02},
    {"grow_max_hits": 10, "vote_from": (1, 5, 10)},
]


def simulated_kitti(raw: Path, seed: int, frames: int, sensor: str) -> Path:
    """The simulator's SemanticKITTI-layout sequence (written once; resumes and checks its parameters)."""
    from sgmos_tools.sim.writer import make_sequence

    return make_sequence(raw, frames=frames, sensor=sensor, seed=seed)


def simulated_store(work: Path, seed: int, frames: int, sensor: str, poses: str) -> SequenceStore:
    """Simulate (once per seed) and preprocess with the given pose source (resumes when already there)."""
    from sgmos_tools.io.kitti_source import KittiSequence
    from sgmos_tools.pipelines.preprocess import preprocess_source
    from sgmos_tools.sensors import get_sensor

    raw = simulated_kitti(work / f"sim-{seed}-{frames}-{sensor}", seed, frames, sensor)
    out = work / f"store-{seed}-{frames}-{sensor}-{poses}"
    # the simulator's beams are evenly spread: no KITTI HDL-64 vertical-angle correction for KISS-ICP
    res = preprocess_source(KittiSequence(raw), out, get_sensor(sensor), poses=poses, report_drift=False,
                            kitti_correction=False)  # fmt: skip
    return res.store


def score(store: SequenceStore, pred_dir: Path) -> dict[str, Any]:
    """Moving IoU (one confusion matrix over all scans) and false-positive rates per kind of static point."""
    from sgmos_tools.store.predictions import read_prediction

    conf = ConfusionMOS()
    fp = {"parked_car": [0, 0], "structure": [0, 0]}
    movable = np.array(sorted(MOVABLE_RAW))
    for i, name in enumerate(store.names):
        gt_raw = store.labels(i)
        pred_raw = read_prediction(pred_dir, name, expected=store.num_points(i))
        conf.add(pred_raw, gt_raw)
        gt, pred, sem = to_mos(gt_raw), to_mos(pred_raw), semantic_of(gt_raw)
        static = gt == MOS_STATIC
        car = static & (sem == 10)
        structure = static & ~np.isin(sem, movable)
        for key, m in (("parked_car", car), ("structure", structure)):
            fp[key][0] += int(np.count_nonzero(pred[m] == MOS_MOVING))
            fp[key][1] += int(np.count_nonzero(m))
    d = conf.as_dict()
    out = {k: d[k] for k in ("iou_moving", "precision", "recall", "gt_moving")}
    for key, (n, tot) in fp.items():
        out[f"fp_rate_{key}"] = n / tot if tot else None
    return out


def map_scores(
    store: SequenceStore,
    work: Path,
    tag: str,
    labels: str = "predictions",
    dilate: float = 0.0,
    dilate_world: float = 0.0,
) -> dict[str, Any]:
    """SA / DA / AA (percent) of the raw-resolution map built with ``labels`` (benchmark radius 0.05 m)."""
    from sgmos_tools.pipelines.build_map import build_map
    from sgmos_tools.pipelines.evaluate_map import evaluate_map

    path = work / f"map-{tag}.ply"
    build_map(store, path, labels=labels, voxel=0.0, drop_moving=True, dilate=dilate, dilate_world=dilate_world)
    r = evaluate_map(path, store)
    return {k: r[k] for k in ("SA", "DA", "AA", "map_points")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[7])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--sensor", default="hdl64-512")
    ap.add_argument("--poses", nargs="+", default=["dataset"])
    ap.add_argument("--grid", action="store_true", help="Try every setting of GRID (tuning seeds only).")
    ap.add_argument("--grid-from", type=int, default=0, help="Skip the first N settings of GRID.")
    ap.add_argument("--set", default="{}", help="JSON parameter overrides for a single run.")
    ap.add_argument("--map", action="store_true", help="Also build the map and score SA/DA/AA.")
    ap.add_argument("--dilate", type=float, default=0.0, help="build-map --dilate for the predicted-label map.")
    ap.add_argument("--work", type=Path, default=Path("/tmp/sgmos-bench-geometric"))
    args = ap.parse_args()
    settings = GRID[args.grid_from :] if args.grid else [json.loads(args.set)]
    rows = []
    for seed, poses in itertools.product(args.seeds, args.poses):
        store = simulated_store(args.work, seed, args.frames, args.sensor, poses)
        for k, params in enumerate(settings):
            shutil.rmtree(store.predictions_dir, ignore_errors=True)  # same settings would resume: start afresh
            t0 = time.perf_counter()
            res = segment_geometric(store, **params)
            row = {"seed": seed, "poses": poses, "params": params, **score(store, res.out_dir)}
            row["s_per_scan"] = round((time.perf_counter() - t0) / len(store), 3)
            if args.map:
                row.update(map_scores(store, args.work, f"{seed}-{poses}-{k}", dilate=args.dilate))
                gt = map_scores(store, args.work, f"{seed}-{poses}-gt", labels="ground-truth")
                row.update({f"gt_labels_{key}": v for key, v in gt.items()})
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("\n| seed | poses | params | moving IoU % | precision % | recall % | FP parked cars % | FP structure % |"
          + (" SA / DA / AA (map) |" if args.map else ""))  # fmt: skip
    print("|---|---|---|---|---|---|---|---|" + ("---|" if args.map else ""))
    for r in rows:
        pct = [f"{100 * r[k]:.2f}" if r[k] is not None else "-" for k in
               ("iou_moving", "precision", "recall", "fp_rate_parked_car", "fp_rate_structure")]  # fmt: skip
        line = f"| {r['seed']} | {r['poses']} | `{json.dumps(r['params'])}` | " + " | ".join(pct) + " |"
        if args.map:
            line += f" {r['SA']:.2f} / {r['DA']:.2f} / {r['AA']:.2f} |"
        print(line)


if __name__ == "__main__":
    main()
