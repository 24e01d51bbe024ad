"""Time the geometric detector's fused visibility test (`count_states`) on one scan of a store.

The scan's points against all its neighbouring scans, as `detect` calls it (the same poses, images and
parameters), best of ``--repeats``, on one numba thread and on all; prints seconds a call and nanoseconds a
point-and-neighbour test. The per-pair `classify` path is run once and must give the same counts.

    python benchmarks/bench_visibility.py out/bench-stages/ki --scan 40 --repeats 12
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np

from sgmos_tools.detect import GeometricDetector
from sgmos_tools.detect.normals import range_image_normals
from sgmos_tools.detect.params import neighbours
from sgmos_tools.detect.visibility import count_states
from sgmos_tools.store import open_store


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store")
    ap.add_argument("--scan", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=12)
    a = ap.parse_args()
    store = open_store(a.store)
    det = GeometricDetector(store)
    p, t = det.params, a.scan
    xyz = store.points(t)[:, :3].astype(np.float64)
    row, col = store.pixels(t)
    on = row >= 0
    active = on & (np.linalg.norm(xyz, axis=1) >= p.ego_range)
    normals = np.full(xyz.shape, np.nan, dtype=np.float32)
    normals[on] = range_image_normals(np.asarray(store.range_image(t)))[row[on], col[on]]
    js = neighbours(t, len(store), p)
    bands = np.asarray(sorted(set(p.vote_from)), dtype=np.int64)
    band_of = np.searchsorted(bands, np.abs(np.asarray(js) - t), side="right")
    Ts = np.stack([det.relative(t, j) for j in js])
    ranges = np.stack([det.ranges(j) for j in js])
    args = (xyz, normals, active, Ts, ranges, band_of, len(bands), store.sensor)
    fast = count_states(*args, **det._test_kwargs(t))
    offsets, states = det.states(t, xyz, normals, active)
    ref = det.states_counts(offsets, states)
    assert all(np.array_equal(x, y) for x, y in zip(fast, ref, strict=True)), "fused counts differ from classify"
    out = {"scan": t, "active points": int(active.sum()), "neighbours": len(js)}
    tests = int(active.sum()) * len(js)
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        numba.set_num_threads(threads)
        best = float("inf")
        for _ in range(a.repeats):
            w = time.perf_counter()
            count_states(*args, **det._test_kwargs(t))
            best = min(best, time.perf_counter() - w)
        out[f"{threads} thread(s)"] = {"s a call": round(best, 4), "ns a test": round(best / tests * 1e9, 1)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
