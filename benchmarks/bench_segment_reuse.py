"""Network segment per-scan time with and without reusing the previous scan's semantic features, in one run.

Three arms run `training.inference.predict_store` (the code path of `segment --model`) over the same store, one
after the other and repeated (``--repeats``, alternating), on one torch thread; the figure is the best pass of each:
recompute with the torch forms of the kNN vote and ASA (the path before reuse and the compiled forms), reuse with
the torch forms, reuse with the compiled forms (today's default on a CPU). The labels of all three must be
identical. ``--batch`` 4 is `segment`'s default.

    python benchmarks/bench_segment_reuse.py --store out/bench-reuse --seed 41 --frames 12            # demo model
    python benchmarks/bench_segment_reuse.py --store out/bench-reuse --seed 41 --frames 12 --width 32 --sensor hdl64
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from sgmos_tools.models.checkpoint import load_checkpoint
from sgmos_tools.models.sgmos import SGMOS
from sgmos_tools.training.demo import demo_checkpoint
from sgmos_tools.training.inference import predict_store
from sgmos_tools.training.simdata import simulated_store

ARMS = {  # (reuse_features, compiled CPU forms of the kNN vote and ASA); (False, False): the path before either
    "recompute, torch forms (before)": (False, False),
    "reuse, torch forms": (True, False),
    "reuse, compiled forms (now)": (True, True),
}


def measure_arms(model: torch.nn.Module, store, *, repeats: int = 2, batch: int = 1) -> dict:
    """Best wall and process-CPU seconds per scan of each arm (alternating, ``repeats`` rounds), the ratios to the
    old path, and whether all arms gave the same labels."""
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    labels: dict[str, list[np.ndarray]] = {}
    list(predict_store(model, store, [0, 1], batch=batch))  # warm-up (also compiles the vote)
    for _ in range(repeats):
        for name, (reuse, compiled) in ARMS.items():
            t0, c0 = time.perf_counter(), time.process_time()
            preds = list(predict_store(model, store, batch=batch, reuse_features=reuse, compiled_vote=compiled,
                                       compiled_asa=compiled))  # fmt: skip
            wall[name] = min(wall.get(name, np.inf), (time.perf_counter() - t0) / len(store))
            cpu[name] = min(cpu.get(name, np.inf), (time.process_time() - c0) / len(store))
            labels[name] = [p.mos for p in preds]
    base = labels["recompute, torch forms (before)"]
    same = all(all(np.array_equal(x, y) for x, y in zip(base, v, strict=True)) for v in labels.values())
    before, reuse_only, now = ARMS
    return {
        "s_per_scan_wall": {k: round(v, 4) for k, v in wall.items()},
        "s_per_scan_cpu": {k: round(v, 4) for k, v in cpu.items()},
        "ratio_reuse_only_wall": round(wall[reuse_only] / wall[before], 3),
        "ratio_reuse_only_cpu": round(cpu[reuse_only] / cpu[before], 3),
        "ratio_now_to_before_wall": round(wall[now] / wall[before], 3),
        "ratio_now_to_before_cpu": round(cpu[now] / cpu[before], 3),
        "labels_identical": same,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", required=True)
    ap.add_argument("--seed", type=int, default=41)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--sensor", default="hdl64-512")
    ap.add_argument("--width", type=int, default=0, help="0: the demo checkpoint; else a random SG-MOS this wide")
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(1)
    store = simulated_store(a.store, seed=a.seed, frames=a.frames, sensor=a.sensor)
    if a.width:
        torch.manual_seed(0)
        model = SGMOS(store.sensor, n_scans=2, width=a.width).eval()
    else:
        model, _ = load_checkpoint(demo_checkpoint())
    res = measure_arms(model, store, repeats=a.repeats, batch=a.batch)
    out = {
        "store": a.store,
        "scans": len(store),
        "sensor": store.sensor.name,
        "model": f"random width {a.width}" if a.width else "demo checkpoint (width 8)",
        "batch": a.batch,
        **res,
        "loadavg": os.getloadavg(),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
