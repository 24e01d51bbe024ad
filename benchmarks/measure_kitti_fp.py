"""Geometric method on real KITTI frame 0 (the six shared scans): motorcyclist points found, false positives by class.

Preprocesses the six real HDL-64E scans of ../shared/data (KITTI 00, frames 0-5) with the dataset's poses and
with KISS-ICP's, runs the geometric detector on frame 0 and counts, against the SemanticKITTI label of frame 0,
the moving points found (of 88) and the static points called moving, per SemanticKITTI class. Only six scans
exist here, so the detector's window is what they give (the issue's 207 were on a 10-scan window);
``--windows`` also measures frame 0 with only the first 2, 3, 4 and 5 scans in the store (issue 22: "over every
window of the real frames you have"), with the reason each missed mover point was missed (``misses``): no
other scan gave evidence (every one occluded it or saw nothing there), other scans saw it occupied and none saw
through (it reads as static), or some saw through but too few for the vote (``min_free``) and growth did not
reach it.

    python benchmarks/measure_kitti_fp.py [--sensor hdl64] [--poses dataset kiss-icp] [--geo key=value ...]
    python benchmarks/measure_kitti_fp.py --windows
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from sgmos_tools.detect import GeometricDetector, GeometricParams, parse_overrides
from sgmos_tools.io.kitti import read_label
from sgmos_tools.labels import MOS_MOVING, RAW_NAMES, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=os.environ.get("SGMOS_TEST_DATA", str(REPO.parent / "shared" / "data")))
    ap.add_argument("--sensor", default="hdl64")
    ap.add_argument("--poses", nargs="+", default=["dataset", "kiss-icp"])
    ap.add_argument("--geo", nargs="*", default=[])
    ap.add_argument("--windows", action="store_true", help="Also frames 0:2 .. 0:5, not only all six scans.")
    a = ap.parse_args()
    seq = Path(a.data) / "semantickitti-00-real" / "sequences" / "00"
    raw = read_label(seq / "labels" / "000000.label")
    gt = to_mos(raw)
    params = GeometricParams(**parse_overrides(a.geo)) if a.geo else GeometricParams()
    ends = [2, 3, 4, 5, None] if a.windows else [None]
    for poses in a.poses:
        for end in ends:
            frames = None if end is None else f"0:{end}"
            with tempfile.TemporaryDirectory() as tmp:
                (res,) = preprocess_input(seq, Path(tmp) / "store", sensor=a.sensor, poses=poses, frames=frames)
                det = GeometricDetector(res.store, params).detect(0)
                scans = len(res.store)
            missed = (det.mos != MOS_MOVING) & (gt == MOS_MOVING)
            f, h = det.n_free[missed], det.n_hit[missed]
            why = {"no evidence": int(np.sum((f == 0) & (h == 0))), "only hits": int(np.sum((f == 0) & (h > 0))),
                   f"free < min_free {params.min_free}": int(np.sum(f > 0))}  # fmt: skip
            moving = det.mos == MOS_MOVING
            tp = int(np.count_nonzero(moving & (gt == MOS_MOVING)))
            fp_mask = moving & (gt != MOS_MOVING)
            by = Counter(RAW_NAMES.get(int(c), str(int(c))) for c in (raw[fp_mask] & 0xFFFF))
            iou = tp / max(int(np.count_nonzero(moving | (gt == MOS_MOVING))), 1)
            print(f"{a.sensor} {poses}, frames 0-{scans - 1}: found {tp}/88, false positives {int(fp_mask.sum())}, "
                  f"IoU {100 * iou:.1f} %")  # fmt: skip
            print("   by class: " + ", ".join(f"{k} {v}" for k, v in by.most_common()))
            print(f"   misses ({int(missed.sum())}): " + ", ".join(f"{k} {v}" for k, v in why.items()))


if __name__ == "__main__":
    main()
