"""preprocess throughput (scans/s) with and without KISS-ICP, and the store's size per scan.

python benchmarks/bench_preprocess.py [--input ../shared/data/semantickitti-00-real/sequences/00]
                                      [--sensor hdl64]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO.parent / "shared" / "data" / "semantickitti-00-real" / "sequences" / "00"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--input", type=Path, default=DEFAULT)
    ap.add_argument("--sensor", default="hdl64")
    args = ap.parse_args()

    import numpy as np

    from sgmos_tools import get_sensor, project
    from sgmos_tools.io.open import open_sources
    from sgmos_tools.pipelines.preprocess import preprocess_source

    project(np.ones((4, 4), np.float32), get_sensor(args.sensor))  # load the compiled kernel first
    sensor = get_sensor(args.sensor)
    with tempfile.TemporaryDirectory() as tmp:
        for label, poses in (
            ("projection + store (dataset poses, no KISS-ICP)", "dataset"),
            ("with KISS-ICP poses", "kiss-icp"),
        ):
            for attempt in range(2):  # the second run is the one reported (warm file cache)
                src = open_sources(args.input)[0]
                out = Path(tmp) / f"{poses}-{attempt}"
                r = preprocess_source(src, out, sensor, poses=poses, report_drift=False)
            size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
            print(
                f"{label:48s}: {r.scans / r.seconds:6.1f} scans/s ({r.scans} scans, {r.seconds:.2f} s), "
                f"store {size / r.scans / 2**20:.2f} MiB/scan (points referenced, not copied)"
            )


if __name__ == "__main__":
    main()
