"""Share of points that win a pixel, and the fill, of real scans in both projection modes (README table).

Real data only: the six KITTI HDL-64E scans and the three Ouster OS-1-128 frames of ../shared/data. A point
"wins" when it is the one its pixel keeps (the others collide with a closer point of the same pixel); fill is
the share of pixels that hold a point. Nothing here was tuned on these scans.

    python benchmarks/measure_projection_modes.py [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from sgmos_tools import get_sensor
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.projection import project

REPO = Path(__file__).resolve().parents[1]


def measure(scans: list[Path], sensor_name: str) -> tuple[float, float, float]:
    """(winning share, fill, valid share) averaged over scans."""
    name, _, mode = sensor_name.partition("~")
    s = get_sensor(name)
    s = s.with_projection(mode) if mode else s
    wins, fills, valid = [], [], []
    for f in scans:
        pts = read_bin(f)
        p = project(pts, s)
        ok = p.row >= 0
        wins.append((p.index >= 0).sum() / max(ok.sum(), 1))
        fills.append((p.index >= 0).mean())
        valid.append(ok.mean())
    return float(np.mean(wins)), float(np.mean(fills)), float(np.mean(valid))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=os.environ.get("SGMOS_TEST_DATA", str(REPO.parent / "shared" / "data")))
    a = ap.parse_args()
    data = Path(a.data)
    kitti = sorted((data / "semantickitti-00-real/sequences/00/velodyne").glob("*.bin"))
    ouster_dir = data / "ouster-os1-128-real"
    ouster = sorted((ouster_dir / "sequences/00/velodyne").glob("*.bin"))
    meta = str(ouster_dir / "OS-1-128_v2.3.0_1024x10.json")
    rows = [
        ("KITTI HDL-64E (6 scans)", kitti, ["hdl64", "hdl64e-beams~uniform", "hdl64e-beams"]),
        ("Ouster OS-1-128 (3 frames)", ouster, ["os1-128", f"{meta}~uniform", meta]),
    ]
    print("| data | sensor | mode | image | points winning a pixel | fill |")
    print("|---|---|---|---|---|---|")
    for label, scans, names in rows:
        for name in names:
            base = get_sensor(name.split("~")[0])
            mode = name.split("~")[1] if "~" in name else base.projection
            win, fill, _ = measure(scans, name)
            shown = Path(name.split("~")[0]).name
            print(f"| {label} | {shown} | {mode} | {base.H} x {base.W} | {100 * win:.2f} % | {100 * fill:.2f} % |")


if __name__ == "__main__":
    main()
