"""Where the geometric method's errors lie around the sensor in labelled stores: misses and false positives by
azimuth (30-degree bins, scan frame) and false positives by range.

Made for issue 22 part 4: on a rolling-shutter log the deskewed store scores below the same log stored skewed
(bench_peers.py, OS1-128 table), and the extra errors gather at the sweep's seam, where the first and last columns
of a sweep were fired a whole sweep apart. Point it at `bench_peers.py`'s stores (``--work``), which keep each
method's labels under ``predictions-METHOD``. ``--deskew-error SEED`` first measures how far deskewing with the
exact poses leaves the points from where the simulator fired them (RMS over every 50th point of every third scan):
if that is small, the loss is the test's, not the deskewing's. ``--firing`` instead labels each store afresh with
``firing_poses`` off and on (deskewed neighbours read as fired) and prints moving IoU / precision / recall of
both. Diagnosis only.

    python benchmarks/bench_peers.py --sensors os1-128-beams --seeds 0 --skews on raw --frames 20 --no-kitti \
        --no-map --work /tmp/bp0
    python benchmarks/diagnose_skew.py /tmp/bp0/store-os1-128-beams-0-20-{on,raw}-512
    python benchmarks/diagnose_skew.py --deskew-error 0 --sensor os1-128-beams
    python benchmarks/diagnose_skew.py --firing /tmp/bp0/store-os1-128-beams-0-20-on-512
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sgmos_tools.labels import MOS_MOVING, to_mos
from sgmos_tools.store import SequenceStore
from sgmos_tools.store.predictions import read_prediction

AZIMUTH_BINS = np.arange(-180, 181, 30)
RANGE_BINS = np.array([0.0, 5.0, 10.0, 20.0, 40.0, np.inf])


def tally(store: SequenceStore, predictions: Path) -> dict[str, np.ndarray]:
    """TP / FP / FN totals, FP and FN counts per azimuth bin and FP counts per range bin over every scan."""
    out = {"totals": np.zeros(3, np.int64), "fp_az": np.zeros(12, np.int64), "fn_az": np.zeros(12, np.int64),
           "fp_range": np.zeros(5, np.int64)}  # fmt: skip
    for i, name in enumerate(store.names):
        labels = store.labels(i)
        if labels is None:
            continue
        gt = to_mos(labels) == MOS_MOVING
        moving = read_prediction(predictions, name, expected=store.num_points(i)) == 251
        xyz = store.points(i)[:, :3].astype(np.float64)
        azimuth = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
        fp, fn = moving & ~gt, ~moving & gt
        out["totals"] += [np.count_nonzero(moving & gt), np.count_nonzero(fp), np.count_nonzero(fn)]
        out["fp_az"] += np.histogram(azimuth[fp], bins=AZIMUTH_BINS)[0]
        out["fn_az"] += np.histogram(azimuth[fn], bins=AZIMUTH_BINS)[0]
        out["fp_range"] += np.histogram(np.linalg.norm(xyz[fp], axis=1), bins=RANGE_BINS)[0]
    return out


def deskew_error(seed: int, sensor: str, frames: int = 20) -> None:
    """Print, for every third scan of the town of ``seed``, the RMS distance between each point deskewed with the
    exact poses (the previous and the next interval's twist) and the point the simulator fired, moved exactly."""
    from sgmos_tools.geometry import invert
    from sgmos_tools.geometry.deskew import deskew, twist_between
    from sgmos_tools.sim.lidar import Simulator
    from sgmos_tools.sim.writer import build_scene

    scene = build_scene(seed, duration=frames / 10.0, actors="frozen")
    sim = Simulator(scene, sensor, rate=10.0, sweep_motion=True)
    poses = np.stack([sim.pose(i) for i in range(frames)])
    origin = invert(scene.ego_pose(0.0))
    for i in range(1, frames - 1, 3):
        f = sim.render_frame(i)
        assert f.point_times is not None  # sweep motion gives every point its time
        t, p = f.point_times[::50], f.points[::50, :3].astype(np.float64)
        fired = invert(poses[i]) @ origin @ scene.ego_pose(sim.stamp(i) + t)  # frame at the stamp <- firing frame
        exact = np.einsum("nij,nj->ni", fired[:, :3, :3], p) + fired[:, :3, 3]
        row = []
        before, after = twist_between(poses[i - 1], poses[i], 0.1), twist_between(poses[i], poses[i + 1], 0.1)
        for name, twist in (("not deskewed", np.zeros(6)), ("previous interval", before), ("next interval", after)):
            d = deskew(p, t, twist)[:, :3] - exact
            row.append(f"{name} {100 * np.sqrt(np.mean(np.sum(d * d, axis=1))):.2f} cm")
        print(f"scan {i}, times {t.min():+.3f} .. {t.max():+.3f} s: " + ", ".join(row))


def firing_on_off(store: SequenceStore) -> str:
    """Moving IoU / precision / recall over every labelled scan with ``firing_poses`` off, then on."""
    from sgmos_tools.detect import GeometricDetector, GeometricParams

    out = []
    for on in (False, True):
        det = GeometricDetector(store, GeometricParams(firing_poses=on))
        tp = fp = fn = 0
        for i in range(len(store)):
            labels = store.labels(i)
            if labels is None:
                continue
            gt, moving = to_mos(labels) == MOS_MOVING, det.detect(i).moving
            tp += int(np.count_nonzero(moving & gt))
            fp += int(np.count_nonzero(moving & ~gt))
            fn += int(np.count_nonzero(~moving & gt))
        out.append(f"{'on' if on else 'off'}: moving IoU {100 * tp / max(tp + fp + fn, 1):.1f} %, precision "
                   f"{100 * tp / max(tp + fp, 1):.1f} %, recall {100 * tp / max(tp + fn, 1):.1f} %")  # fmt: skip
    return "firing poses " + " | ".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stores", type=Path, nargs="*")
    ap.add_argument("--deskew-error", type=int, metavar="SEED", help="measure deskewing itself on this town")
    ap.add_argument("--sensor", default="os1-128-beams", help="for --deskew-error")
    ap.add_argument("--firing", action="store_true", help="firing_poses off and on instead of the histograms")
    ap.add_argument("--method", default="geometric", help="the predictions-METHOD folder to read")
    a = ap.parse_args()
    if a.deskew_error is not None:
        deskew_error(a.deskew_error, a.sensor)
    heads = " ".join(f"{lo:>5d}" for lo in AZIMUTH_BINS[:-1])
    for root in a.stores:
        if a.firing:
            print(f"{root.name}: {firing_on_off(SequenceStore(root))}", flush=True)
            continue
        t = tally(SequenceStore(root), root / f"predictions-{a.method}")
        tp, fp, fn = (int(v) for v in t["totals"])
        print(f"{root.name}: TP {tp}, FP {fp}, FN {fn}, moving IoU {100 * tp / max(tp + fp + fn, 1):.1f} %")
        print(f"   azimuth from  {heads}")
        print("   false pos.    " + " ".join(f"{v:5d}" for v in t["fp_az"]))
        print("   misses        " + " ".join(f"{v:5d}" for v in t["fn_az"]))
        print("   FP by range 0-5-10-20-40-inf m: " + " ".join(str(int(v)) for v in t["fp_range"]))


if __name__ == "__main__":
    main()
