"""Projection ms per HDL-64 scan: the numba kernel against the numpy reference, in one run.

Reports min and median (the machine is shared and noisy), interleaved in one run with the kernel's libm-only path
(fast=False: scalar atan2/asin per point, what the SIMD fast path replaced); and numba's compile time with a cold
cache and the load time with a warm cache (each in a fresh process, since numba caches compiled kernels on disk).

    python benchmarks/bench_projection.py [--repeat 30] [--sensor hdl64]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
SCAN = REPO.parent / "shared" / "data" / "semantickitti-00-real" / "sequences" / "00" / "velodyne" / "000000.bin"

_FIRST_CALL = (
    "import time, numpy as np; t=time.perf_counter(); from sgmos_tools import project, get_sensor; "
    "project(np.ones((10, 4), np.float32), get_sensor('hdl64')); print(time.perf_counter()-t)"
)


def first_call_seconds(cache_dir: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--sensor", default="hdl64")
    args = ap.parse_args()

    from projection_reference import reference_project

    from sgmos_tools import get_sensor, project
    from sgmos_tools.io.kitti import read_bin
    from sgmos_tools.projection import Projection, numba_kernel

    sensor = get_sensor(args.sensor)
    pts = read_bin(SCAN)
    with tempfile.TemporaryDirectory() as cache:
        cold = first_call_seconds(cache)
        warm = first_call_seconds(cache)

    def project_libm() -> Projection:
        """project() with the kernel's libm-only path."""
        H, W = sensor.H, sensor.W
        image = np.zeros((5, H, W), dtype=np.float32)
        image[0] = -1.0
        index = np.full((H, W), -1, dtype=np.int32)
        row, col = np.empty(len(pts), np.int32), np.empty(len(pts), np.int32)
        lim = (sensor.fov_up_rad, sensor.fov_down_rad, H, W, float(sensor.min_range), float(sensor.max_range))
        numba_kernel.project_kernel(pts, *lim, image, index, row, col, fast=False)
        return Projection(image, index, row, col)

    runs = {"numba kernel": lambda: project(pts, sensor), "numba, libm path": project_libm}
    runs["numpy reference"] = lambda: reference_project(pts, sensor)
    times: dict[str, list[float]] = {name: [] for name in runs}
    results = {name: f() for name, f in runs.items()}  # compile / load in this process
    for _ in range(args.repeat):
        for name, f in runs.items():  # interleaved, so load changes hit every variant alike
            t = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - t)
    ref = results["numpy reference"]
    for name in ("numba kernel", "numba, libm path"):
        p = results[name]
        same = [np.array_equal(a, b) for a, b in zip((p.image, p.index, p.row, p.col), ref, strict=True)]
        assert all(same), f"{name} disagrees with the reference"
    print(f"scan: {pts.shape[0]} points, sensor {sensor.name} {sensor.H}x{sensor.W}, {os.cpu_count()} cores")
    print(f"{'ms/scan':18s}   min  median  (of {args.repeat})")
    for name, ts in times.items():
        print(f"{name:18s} {1e3 * min(ts):6.2f} {1e3 * np.median(ts):6.2f}")
    rf = np.asarray(times["numpy reference"])
    for name in ("numba kernel", "numba, libm path"):
        nb = np.asarray(times[name])
        print(
            f"speed-up, {name:16s}: {rf.min() / nb.min():5.1f} x (min)  {np.median(rf) / np.median(nb):5.1f} x (median)"
        )
    print("the kernel runs on one thread (numba threads do not change it)")
    print(f"first call, cold numba cache (compile): {cold:.2f} s; warm cache (load): {warm:.2f} s")


if __name__ == "__main__":
    main()
