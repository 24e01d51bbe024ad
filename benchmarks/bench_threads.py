"""Torch CPU threads and `segment --model demo` speed: the measurement behind `--threads`' default.

Renders a small held-out simulated store once (seed 21, hdl64-512), then runs `sgmos-tools segment --model demo
--threads N --force` in a fresh process for each N and repeat, timing the whole command (start-up included) and
reading the scans/s the command reports; records the 1-minute load average before each run, since the machine is
shared. Writes the rows as JSON (``--json-out``, read by ``benchmarks/readme_tables.py``).

    python benchmarks/bench_threads.py --threads 1 2 0 --repeats 2 --json-out benchmarks/results/threads.json
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--store", type=Path, default=Path("/tmp/bench-threads-store"))
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2, 0], help="0: torch's default (one per core)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json-out", type=Path)
    a = ap.parse_args()
    if not a.store.parent.is_dir():
        ap.error(f"--store {a.store}: folder {a.store.parent} does not exist")
    from sgmos_tools.training.simdata import simulated_store

    simulated_store(a.store, seed=21, frames=a.frames)
    exe = Path(sys.executable).with_name("sgmos-tools")
    rows = []
    for rep in range(a.repeats):
        for n in a.threads:
            load = os.getloadavg()[0]
            out = a.store.parent / f"{a.store.name}-pred-t{n}"
            shutil.rmtree(out, ignore_errors=True)  # a rerun with the same settings would resume, not segment
            cmd = [str(exe), "segment", str(a.store), "--model", "demo", "--threads", str(n), "--out", str(out)]
            t0 = time.perf_counter()
            res = subprocess.run([*cmd, "-q"], capture_output=True, text=True, check=True)
            wall = time.perf_counter() - t0
            rate = re.search(r"([\d.]+) scans/s", " ".join(res.stderr.split()))
            row = {"threads": n, "repeat": rep, "scans": a.frames, "command_s": round(wall, 1),
                   "scans_per_s": float(rate.group(1)) if rate else None, "load_1min": round(load, 1),
                   "cores": os.cpu_count()}  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
    if a.json_out:
        a.json_out.write_text(json.dumps({"benchmark": "threads", "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
