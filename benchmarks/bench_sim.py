"""Benchmark of `sgmos-tools simulate`: scans per second (steady state, and end to end including building the
scene and its ray-casting structure), and where the time of one scan goes.

    python benchmarks/bench_sim.py                      # hdl64, 100 scans, KITTI output
    python benchmarks/bench_sim.py --sensor hdl64-512 --frames 50 --format both --repeats 3

Prints the load average too: on a shared machine other jobs slow everything down, so compare runs made at the
same load (the best of several repeats is the figure least disturbed by others).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def stages(sensor: str, seed: int, n: int = 30) -> dict[str, float]:
    """Median milliseconds per scan of the stages of one render (after a warm-up)."""
    import open3d as o3d

    from sgmos_tools.io.kitti import write_bin, write_label
    from sgmos_tools.sim import Simulator, build_scene
    from sgmos_tools.sim.kernels import make_rays

    sim = Simulator(build_scene(seed, duration=n / 10 + 1), sensor)
    sim.render_frame(0)
    out: dict[str, list[float]] = {k: [] for k in ("rays", "static_cast", "actors", "render_total", "write")}
    tmp = Path(tempfile.mkdtemp())
    try:
        for i in range(n):
            t = i / sim.rate
            T = sim.scene.ego_pose(t)
            rays = np.empty((sim.directions.shape[0], 6), dtype=np.float32)
            t0 = time.perf_counter()
            make_rays(sim.directions, T[:3, :3], T[:3, 3], rays)
            t1 = time.perf_counter()
            sim._static.cast_rays(o3d.core.Tensor(rays))
            t2 = time.perf_counter()
            sim._actors.posed(t, T, sim.sensor.W, sim._pitch, sim._reach, i)
            t3 = time.perf_counter()
            f = sim.render_frame(i)
            t4 = time.perf_counter()
            write_bin(tmp / "x.bin", f.points)
            write_label(tmp / "x.label", f.labels)
            t5 = time.perf_counter()
            for k, v in zip(out, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True):
                out[k].append(v * 1e3)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {k: round(float(np.median(v)), 2) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensor", default="hdl64")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--format", default="kitti", choices=["kitti", "mcap", "both"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from sgmos_tools.sim.writer import write_sequence

    load0 = os.getloadavg()[0]
    runs = []
    for _ in range(args.repeats):
        work = Path(tempfile.mkdtemp(prefix="bench_sim_"))
        stamps: list[float] = []
        try:
            t0 = time.perf_counter()
            r = write_sequence(
                work,
                frames=args.frames,
                sensor=args.sensor,
                seed=args.seed,
                fmt=args.format,
                on_frame=lambda _i, s=stamps: s.append(time.perf_counter()),
            )
            wall = time.perf_counter() - t0
            steady = (len(stamps) - 1) / (stamps[-1] - stamps[0])  # scans written per second after the first
            runs.append({"seconds": wall, "scans_per_s": args.frames / wall, "steady": steady, "points": r["points"]})
        finally:
            shutil.rmtree(work, ignore_errors=True)
    result = {
        "sensor": args.sensor,
        "frames": args.frames,
        "format": args.format,
        "cores": os.cpu_count(),
        "load_before": round(load0, 2),
        "load_after": round(os.getloadavg()[0], 2),
        "setup_s": round(float(np.median([r["seconds"] - args.frames / r["steady"] for r in runs])), 2),
        "steady_scans_per_s_best": round(max(r["steady"] for r in runs), 1),
        "steady_scans_per_s_median": round(float(np.median([r["steady"] for r in runs])), 1),
        "scans_per_s_best": round(max(r["scans_per_s"] for r in runs), 1),
        "scans_per_s_median": round(float(np.median([r["scans_per_s"] for r in runs])), 1),
        "points_per_scan": round(runs[0]["points"] / args.frames),
        "stage_ms_median": stages(args.sensor, args.seed),
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    for k, v in result.items():
        print(f"{k:>20}: {v}")


if __name__ == "__main__":
    main()
