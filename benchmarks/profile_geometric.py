"""Where the geometric detector's time goes: cProfile of a few scans of a store, after one warm-up scan.

python benchmarks/profile_geometric.py STORE --first 40 --scans 8
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

from sgmos_tools.detect import GeometricDetector
from sgmos_tools.store import open_store


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store")
    ap.add_argument("--first", type=int, default=40, help="warm-up scan; the profiled ones follow it")
    ap.add_argument("--scans", type=int, default=8)
    ap.add_argument("--top", type=int, default=18)
    a = ap.parse_args()
    det = GeometricDetector(open_store(a.store))
    det.detect(a.first)  # compiles the numba kernels and fills the caches
    c0 = time.process_time()
    prof = cProfile.Profile()
    prof.enable()
    for t in range(a.first + 1, a.first + 1 + a.scans):
        det.detect(t)
    prof.disable()
    print(f"process CPU s per scan: {(time.process_time() - c0) / a.scans:.3f}")
    pstats.Stats(prof).sort_stats("tottime").print_stats(a.top)


if __name__ == "__main__":
    main()
