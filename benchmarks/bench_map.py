"""build-map memory and speed on a long simulated sequence: scans/s and peak RSS for the first 250 and all 1000
scans. Each measurement runs in a fresh process so its peak RSS is its own.

    python benchmarks/bench_map.py --store /tmp/bench-map-store --frames 1000        # renders the store once
    python benchmarks/bench_map.py --store /tmp/bench-map-store --counts 250 1000 --voxel 0.1 --loop 250
    python benchmarks/bench_map.py --store /tmp/map-scores-store --scores 20     # the README's SA/DA/AA table

"drive" is the simulated drive itself (the map grows as new streets come into view); "loop of 250" cycles its first
250 scans four times (same streets again), which shows what the scan count alone does to memory.

The store is rendered by the simulator (sgmos_tools.sim) at hdl64-512 and cached; a second run reuses it.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def make_store(root: Path, frames: int, sensor: str, seed: int) -> None:
    from sgmos_tools.projection import project
    from sgmos_tools.sim import Simulator, build_scene
    from sgmos_tools.store import ScanRecord, StoreWriter, open_store

    try:
        if len(open_store(root)) >= frames:
            return
    except Exception:
        pass
    sim = Simulator(build_scene(seed, duration=frames / 10.0 + 5.0), sensor)
    writer = StoreWriter(root, sensor=sim.sensor, params={"source": "bench-map-sim", "frames": frames, "seed": seed})
    poses, records = [], []
    t0 = time.perf_counter()
    for i in range(frames):
        name = f"{i:06d}"
        if writer.is_done(name):  # resumed: the scan is on disk
            pose, n = sim.pose(i), (root / "points" / f"{name}.bin").stat().st_size // 16
        else:
            pts, labels, pose = sim.render(i)
            proj = project(pts, sim.sensor)
            writer.write_scan(
                name, points=pts, image=proj.image, index=proj.index, row=proj.row, col=proj.col, labels=labels
            )
            n = pts.shape[0]
        poses.append(pose)
        records.append(ScanRecord(name, n))
        if i % 100 == 0:
            print(f"  rendered {i}/{frames} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    writer.finalize(
        records,
        poses=np.stack(poses),
        times=np.arange(frames) / sim.rate,
        poses_source="dataset",
        has_labels=True,
        has_point_times=False,
    )


def make_loop_store(base: Path, root: Path, frames: int, period: int) -> None:
    """A store whose scan i is scan i % period of ``base`` (files linked, poses repeated): the same streets driven
    again and again, so the map stops growing while the scans go on."""
    from sgmos_tools.store import ScanRecord, StoreWriter, open_store

    src = open_store(base)
    try:
        if len(open_store(root)) == frames:
            return
    except Exception:
        pass
    writer = StoreWriter(root, sensor=src.sensor, params={"source": f"loop of {base}", "period": period}, force=True)
    records = []
    for i in range(frames):
        j = i % period
        for sub, ext in (
            ("points", ".bin"),
            ("labels", ".label"),
            ("pixels", ".npy"),
            ("index", ".npy"),
            ("range", ".npy"),
        ):
            (root / sub).mkdir(exist_ok=True)
            link = root / sub / f"{i:06d}{ext}"
            if not link.exists():
                link.symlink_to(base.resolve() / sub / f"{src.names[j]}{ext}")
        records.append(ScanRecord(f"{i:06d}", src.num_points(j)))
    idx = np.arange(frames) % period
    writer.finalize(
        records,
        poses=src.poses[idx],
        times=np.arange(frames) * 0.1,
        poses_source="dataset",
        has_labels=True,
        has_point_times=False,
    )


def scores_table(root: Path, frames: int, sensor: str, seed: int, json_out: Path | None = None) -> list[dict]:
    """The README's SA / DA / AA table: ground truth and geometric predictions on a short simulated sequence.

    One JSON row per map; with ``json_out`` the rows go to that file, which ``benchmarks/readme_tables.py``
    turns into the README's table.
    """
    from sgmos_tools.pipelines.build_map import build_map
    from sgmos_tools.pipelines.evaluate_map import evaluate_map
    from sgmos_tools.pipelines.segment_geometric import segment_geometric
    from sgmos_tools.store import open_store

    make_store(root, frames, sensor, seed)
    store = open_store(root)
    segment_geometric(store)  # resumes when done
    runs = [("ground-truth", v, {}) for v in (0.0, 0.02, 0.05, 0.1)] + [
        ("predictions", 0.0, {}),
        ("predictions", 0.0, {"dilate": 0.3}),
        ("predictions", 0.0, {"vote": 0.5}),
        ("predictions", 0.1, {"vote": 0.5}),
    ]
    rows = []
    for labels, voxel, kw in runs:
        out = root.parent / f"{root.name}-scores.pcd"
        build_map(store, out, labels=labels, voxel=voxel, **kw)
        e = evaluate_map(out, store)
        row = {"labels": labels, "voxel": voxel, "options": kw}
        row |= {k: e[k] for k in ("SA", "DA", "AA", "DA_nn", "ghost_map_points")}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if json_out is not None:
        meta = {"benchmark": "map-scores", "frames": frames, "sensor": sensor, "seed": seed}
        json_out.write_text(json.dumps({**meta, "rows": rows}, indent=1) + "\n")
    return rows


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def run_one(store_path: Path, count: int, voxel: float, out: Path) -> dict:
    """One build-map over the first ``count`` scans, in this process."""
    from sgmos_tools.pipelines.build_map import build_map
    from sgmos_tools.store import open_store

    store = open_store(store_path)
    # warm the numba kernels on 2 scans so compilation does not count as work
    build_map(store, out, labels="ground-truth", voxel=voxel or 0.1, frames="0:2")
    rss0 = peak_rss_mb()
    r = build_map(store, out, labels="ground-truth", voxel=voxel, frames=f"0:{count}", dynamic_out=None)
    points = sum(store.num_points(i) for i in range(count))
    return {
        "scans": r.scans,
        "voxel": voxel,
        "seconds": round(r.seconds, 2),
        "scans_per_s": round(r.scans_per_second, 1),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "rss_after_warmup_mb": round(rss0, 1),
        "map_points": r.map_points,
        "points_read": r.points_read,
        "all_scans_stacked_mb": round(points * 16 / 2**20, 1),
        "map_bytes_mb": round(out.stat().st_size / 2**20, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--store", type=Path, default=Path("/tmp/bench-map-store"))
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--counts", type=int, nargs="+", default=[250, 1000])
    ap.add_argument("--voxel", type=float, default=0.1)
    ap.add_argument("--sensor", default="hdl64-512")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loop", type=int, default=250, help="also a store cycling the first N scans (0: no)")
    ap.add_argument("--scores", type=int, metavar="FRAMES", help="score maps (the README's SA/DA/AA table) instead")
    ap.add_argument("--json-out", type=Path, help="with --scores: write the rows here (benchmarks/results/)")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: measure one count in this process
    a = ap.parse_args()
    out = a.store.parent / f"{a.store.name}-map.pcd"
    if a.scores:
        scores_table(a.store, a.scores, a.sensor, a.seed, a.json_out)
        return
    if a.one:
        print(json.dumps(run_one(a.store, a.one, a.voxel, out)))
        return
    make_store(a.store, max(a.frames, *a.counts), a.sensor, a.seed)
    stores = [("drive", a.store)]
    if a.loop:
        loop = a.store.parent / f"{a.store.name}-loop{a.loop}"
        make_loop_store(a.store, loop, max(a.counts), a.loop)
        stores.append((f"loop of {a.loop}", loop))
    rows = []
    for kind, path in stores:
        for n in a.counts:
            cmd = [sys.executable, __file__, "--store", str(path), "--voxel", str(a.voxel), "--one", str(n)]
            res = subprocess.run(cmd, capture_output=True, text=True, check=True)
            rows.append({"sequence": kind, **json.loads(res.stdout.strip().splitlines()[-1])})
            print(json.dumps(rows[-1]))
    print(
        "\n| sequence | scans | voxel (m) | scans/s | peak RSS (MB) | RSS after imports (MB) | map voxels "
        "| bytes per voxel | all scans stacked (MB) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        per_voxel = (r["peak_rss_mb"] - r["rss_after_warmup_mb"]) * 2**20 / max(r["map_points"], 1)
        print(
            f"| {r['sequence']} | {r['scans']} | {r['voxel']} | {r['scans_per_s']} | {r['peak_rss_mb']} | "
            f"{r['rss_after_warmup_mb']} | {r['map_points']:,} | {per_voxel:.0f} | {r['all_scans_stacked_mb']} |"
        )


if __name__ == "__main__":
    main()
