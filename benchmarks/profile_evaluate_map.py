"""Where evaluate-map's time goes (cProfile after a 3-scan warm-up), or, with --scores, the scores of several maps
against one store with their CPU seconds (to check that a faster scorer gives the same figures).

python benchmarks/profile_evaluate_map.py MAP STORE
python benchmarks/profile_evaluate_map.py STORE --scores MAP [MAP ...]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import time

from sgmos_tools.pipelines.evaluate_map import evaluate_map

KEYS = ("SA", "DA", "AA", "HA", "static_points", "static_kept", "dynamic_points", "dynamic_kept", "DA_nn",
        "ghost_map_points")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", help="MAP STORE, or STORE with --scores")
    ap.add_argument("--scores", nargs="+", metavar="MAP")
    ap.add_argument("--top", type=int, default=15)
    a = ap.parse_args()
    if a.scores:
        out = {}
        for m in a.scores:
            c = time.process_time()
            r = evaluate_map(m, a.paths[0])
            out[m] = {k: r[k] for k in KEYS} | {"cpu_s": round(time.process_time() - c, 2)}
        print(json.dumps(out, indent=1))
        return
    m, s = a.paths
    evaluate_map(m, s, frames="0:3")  # compiles the kernels
    c, w = time.process_time(), time.perf_counter()
    prof = cProfile.Profile()
    prof.enable()
    r = evaluate_map(m, s)
    prof.disable()
    print(f"CPU s {time.process_time() - c:.2f}, wall s {time.perf_counter() - w:.2f}, SA {r['SA']}, DA {r['DA']}")
    pstats.Stats(prof).sort_stats("tottime").print_stats(a.top)


if __name__ == "__main__":
    main()
