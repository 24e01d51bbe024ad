"""The whole job, as a user runs it: one log -> labels + cleaned map, ours against DUFOMap at the same thread count.

Simulates a drive (KITTI layout, the table's own columns) once, then times ``sgmos-tools run LOG --out DIR`` with
the default method and with ``--method dufomap`` (the peer behind the same interface: the same preprocess and
build-map), alternating, ``--repeat`` times each, in fresh processes (imports and the compiled kernels' cache
loads count, as for a user). Reports wall seconds, the stages' seconds from ``run --json``, and the labels' moving
IoU / precision / recall against the simulator's ground truth. Both methods use every core the process may use
(DUFOMap's num_threads and numba's default); run it on an otherwise idle machine.

    python benchmarks/bench_job.py --sensor hdl64e-beams --frames 80 --seed 7 --repeat 2 \\
        --json-out benchmarks/results/job.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench_geometric import score

from sgmos_tools.store import open_store

METHODS = ("geometric", "dufomap")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensor", default="hdl64e-beams")
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--work", type=Path, default=Path("/tmp/sgmos-bench-job"))
    ap.add_argument("--json-out", type=Path)
    a = ap.parse_args()
    exe = [sys.executable, "-m", "sgmos_tools.cli.main"]
    sim = a.work / f"sim-{a.sensor}-{a.seed}-{a.frames}"
    if not (sim / ".written").is_file():
        shutil.rmtree(sim, ignore_errors=True)
        cmd = [*exe, "simulate", str(sim), "--frames", str(a.frames), "--sensor", a.sensor, "--seed", str(a.seed)]
        subprocess.run([*cmd, "-q"], check=True, stdout=subprocess.DEVNULL)
        (sim / ".written").write_text("ok\n")
    log = sim / "sequences" / "00"
    rows: list[dict[str, Any]] = []
    for k in range(a.repeat):
        for method in METHODS:
            out = a.work / f"run-{method}"
            shutil.rmtree(out, ignore_errors=True)
            t0 = time.perf_counter()
            done = subprocess.run([*exe, "run", str(log), "--out", str(out), "--method", method, "--json", "-q"],
                                  check=True, capture_output=True, text=True)  # fmt: skip
            wall = time.perf_counter() - t0
            res = json.loads(done.stdout)
            store = open_store(out / "store")
            labels = score(store, out / "store" / "predictions")
            row = {"method": method, "repeat": k, "wall_s": round(wall, 2), "job_s": res["seconds"],
                   "stage_s": res["stage_seconds"], "scans": len(store),
                   "image": f"{store.sensor.H}x{store.sensor.W}", **labels}  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
    print()
    print("| method | wall s (each run) | preprocess / segment / build-map s | moving IoU % | precision % | recall % |")
    print("|---|---|---|---:|---:|---:|")
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        stages = " / ".join(f"{mine[-1]['stage_s'][s]:.1f}" for s in ("preprocess", "segment", "build-map"))
        walls = ", ".join(f"{r['wall_s']:.1f}" for r in mine)
        r = mine[-1]
        print(f"| {method} | {walls} | {stages} | {100 * r['iou_moving']:.1f} | {100 * r['precision']:.1f} | "
              f"{100 * r['recall']:.1f} |")  # fmt: skip
    if a.json_out is not None:
        command = (f"python benchmarks/bench_job.py --sensor {a.sensor} --frames {a.frames} --seed {a.seed} "
                   f"--repeat {a.repeat} --json-out {a.json_out}")  # fmt: skip
        meta = {"benchmark": "job", "sensor": a.sensor, "frames": a.frames, "seed": a.seed, "repeat": a.repeat,
                "cores": len(os.sched_getaffinity(0)), "command": command}  # fmt: skip
        tmp = a.json_out.with_name(f".{a.json_out.name}.tmp")
        tmp.write_text(json.dumps({**meta, "rows": rows}, indent=1) + "\n")
        tmp.replace(a.json_out)


if __name__ == "__main__":
    main()
