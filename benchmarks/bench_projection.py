"""Projection ms per HDL-64 scan: the numba kernel against the numpy reference, in one run.

Also reports numba's compile time with a cold cache and the load time with a warm cache (each in a fresh
process, since numba caches compiled kernels on disk).

    python benchmarks/bench_projection.py [--repeat 20] [--sensor hdl64]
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

    sensor = get_sensor(args.sensor)
    pts = read_bin(SCAN)
    with tempfile.TemporaryDirectory() as cache:
        cold = first_call_seconds(cache)
        warm = first_call_seconds(cache)
    project(pts, sensor)  # compile / load in this process
    t_numba, t_ref = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        p = project(pts, sensor)
        t_numba.append(time.perf_counter() - t)
        t = time.perf_counter()
        ref = reference_project(pts, sensor)
        t_ref.append(time.perf_counter() - t)
    assert np.array_equal(p.image, ref[0]), "backends disagree"
    nb, rf = 1e3 * np.median(t_numba), 1e3 * np.median(t_ref)
    print(f"scan: {pts.shape[0]} points, sensor {sensor.name} {sensor.H}x{sensor.W}, {os.cpu_count()} cores")
    print(f"numba kernel     : {nb:7.2f} ms/scan (median of {args.repeat})")
    print(f"numpy reference  : {rf:7.2f} ms/scan")
    print(f"speed-up         : {rf / nb:7.1f} x")
    print(f"first call, cold numba cache (compile): {cold:.2f} s; warm cache (load): {warm:.2f} s")


if __name__ == "__main__":
    main()
