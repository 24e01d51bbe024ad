"""Streaming benchmark for robot logs: scans/s and peak memory while reading logs of growing size.

Writes HDL-64-sized scans (about 124k points, float32 x, y, z, intensity, t; a real KITTI scan with per-scan
jitter) into a log in /tmp, then reads it back in a fresh process per size: every scan decoded from its
PointCloud2 field table, as `sgmos-tools preprocess` receives them. Peak RSS that stays the same from the
smallest to the largest log shows the reader is flat in the log's length. Finally a short preprocess of the
smallest log (hdl64 projection, store writes, poses from the log's /pose topic, and KISS-ICP, which preprocess
still runs for its drift report) gives the end-to-end rate. Logs are deleted afterwards.

    python benchmarks/bench_logs.py                          # 0.5 GB and 2 GB MCAP logs
    python benchmarks/bench_logs.py --sizes 0.5,2 --formats mcap,ros1-bag,ros2-bag
    python benchmarks/bench_logs.py --compression zstd       # MCAP chunks compressed (sizes are point data)
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
KITTI_SCAN = REPO.parent / "shared" / "data" / "semantickitti-00-real" / "sequences" / "00" / "velodyne" / "000000.bin"
T0 = 1_700_000_000.0


def base_scan() -> np.ndarray:
    from sgmos_tools.io.kitti import read_bin

    if KITTI_SCAN.is_file():
        return read_bin(KITTI_SCAN)
    rng = np.random.default_rng(0)  # fall back to a random cloud of the same size
    return rng.normal(scale=10.0, size=(124_668, 4)).astype(np.float32)


def write_log(path: Path, fmt: str, gigabytes: float, compression: str = "none") -> tuple[int, float]:
    """Write scans until they hold ``gigabytes`` of point data; returns (scans, seconds)."""
    from sgmos_tools.io.logs.mcap import McapScanWriter
    from sgmos_tools.io.logs.rosbag import BagScanWriter
    from sgmos_tools.io.ros.pointcloud2 import pack_cloud, scan_columns

    pts = base_scan()
    az = np.arctan2(pts[:, 1], pts[:, 0])
    sweep = ((az + np.pi) / (2 * np.pi) * 0.1).astype(np.float32)
    per_scan = pts.shape[0] * 20  # bytes of point data per scan
    n = int(np.ceil(gigabytes * 1e9 / per_scan))
    rng = np.random.default_rng(0)
    if fmt == "mcap":
        w = McapScanWriter(path, compression=compression)
    else:
        w = BagScanWriter(path, profile="ros1" if fmt == "ros1-bag" else "ros2")
    t = time.perf_counter()
    with w:
        for i in range(n):
            p = pts.copy()
            p[:, :3] += rng.normal(scale=0.01, size=3).astype(np.float32)
            w.write_cloud(pack_cloud(scan_columns(p, sweep)), T0 + 0.1 * i)
            pose = np.eye(4)
            pose[0, 3] = 0.8 * i
            w.write_pose(pose, T0 + 0.1 * i)
    return n, time.perf_counter() - t


def log_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*")) if path.is_dir() else path.stat().st_size


def read_child(path: str) -> None:
    """Child process: stream every scan of the log; print JSON with scans, points, seconds and peak RSS."""
    from sgmos_tools.io.open import open_sources

    t = time.perf_counter()
    [src] = open_sources(path)
    n = pts = 0
    for scan in src:
        n += 1
        pts += scan.points.shape[0]
    dt = time.perf_counter() - t
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB
    print(json.dumps({"scans": n, "points": pts, "seconds": dt, "peak_rss_mib": rss, "warnings": src.warnings}))


def preprocess_child(path: str, out: str, frames: str) -> None:
    from sgmos_tools.pipelines.preprocess import preprocess_input

    t = time.perf_counter()
    [res] = preprocess_input(path, out, sensor="hdl64", poses_topic="/pose", frames=frames, force=True)
    dt = time.perf_counter() - t
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"scans": res.scans, "seconds": dt, "peak_rss_mib": rss}))


def run_child(*args: str) -> dict:
    out = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="0.5,2", help="log sizes in GB, comma-separated")
    ap.add_argument("--formats", default="mcap", help="mcap, ros1-bag, ros2-bag (comma-separated)")
    ap.add_argument("--compression", default="none", help="MCAP chunk compression: none, zstd or lz4")
    ap.add_argument("--preprocess-scans", type=int, default=60, help="scans for the end-to-end preprocess rate")
    ap.add_argument("--tmp", default=tempfile.gettempdir(), help="existing folder for the logs (deleted after)")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if not Path(a.tmp).is_dir():
        ap.error(f"--tmp {a.tmp}: no such folder (create it first, or leave --tmp out for {tempfile.gettempdir()})")
    if a.child:
        read_child(*a.child[1:]) if a.child[0] == "read" else preprocess_child(*a.child[1:])
        return
    rows = []
    work = Path(tempfile.mkdtemp(prefix="bench_logs_", dir=a.tmp))
    try:
        for fmt in a.formats.split(","):
            for gb in (float(s) for s in a.sizes.split(",")):
                suffix = {"mcap": ".mcap", "ros1-bag": ".bag", "ros2-bag": ""}[fmt]
                path = work / f"log_{gb:g}gb{suffix}"
                _n, wsec = write_log(path, fmt, gb, a.compression)
                size = log_size(path)
                r = run_child("--child", "read", str(path))
                row = {
                    "format": fmt if fmt != "mcap" or a.compression == "none" else f"mcap-{a.compression}",
                    "log_gb": round(size / 1e9, 2),
                    "scans": r["scans"],
                    "write_s": round(wsec, 1),
                    "read_s": round(r["seconds"], 1),
                    "scans_per_s": round(r["scans"] / r["seconds"], 1),
                    "mb_per_s": round(size / 1e6 / r["seconds"], 0),
                    "peak_rss_mib": round(r["peak_rss_mib"], 0),
                }
                if gb == min(float(s) for s in a.sizes.split(",")) and a.preprocess_scans:
                    p = run_child("--child", "pre", str(path), str(work / "store"), f"0:{a.preprocess_scans}")
                    row["preprocess_scans_per_s"] = round(p["scans"] / p["seconds"], 1)
                    row["preprocess_peak_rss_mib"] = round(p["peak_rss_mib"], 0)
                    shutil.rmtree(work / "store", ignore_errors=True)
                rows.append(row)
                print(json.dumps(row), flush=True)
                shutil.rmtree(path) if path.is_dir() else path.unlink()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    cols = list(rows[0])
    print("\n| " + " | ".join(cols) + " |\n|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(str(r.get(c, "")) for c in cols) + " |")


if __name__ == "__main__":
    main()
