"""Which rule of the geometric method drops moving objects at close approach (issue 22, part 3).

Simulates a tuning sequence (one pose per scan, the sensor's beam table, projected uniform at ``--width``), finds
the object views nearer than ``--range`` metres (median range of their points) that the detector misses whole
(under 10 % of their points labelled moving), and for each prints the FREE / HIT answers of every neighbouring
scan for the object's points and the object's recall with the detector as it is and with one rule switched off
at a time (``--variants``, each a space-separated list of key=value overrides). Diagnosis only: never point it at
a seed you report.

    python benchmarks/diagnose_close.py --seed 0 --frames 30
    python benchmarks/diagnose_close.py --seed 3 --frames 40 --variants "lateral_margin=0" "max_view_change=20"
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sgmos_tools import get_sensor
from sgmos_tools.detect import GeometricDetector, GeometricParams, parse_overrides
from sgmos_tools.detect.visibility import FREE, HIT
from sgmos_tools.labels import MOS_MOVING, RAW_NAMES, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.sim.writer import write_sequence
from sgmos_tools.store import SequenceStore

VARIANTS = ["lateral_margin=0", "window_rows=0 window_cols=0", "max_incidence=89", "refine_poses=false", "tau0=0.1"]


def store_for(work: Path, sensor: str, seed: int, frames: int, width: int) -> SequenceStore:
    """The simulated sequence's store (written once under ``work``)."""
    raw = work / f"sim-{sensor}-{seed}-{frames}"
    if not (raw / "sequences" / "00").exists():
        write_sequence(raw, frames=frames, sensor=sensor, seed=seed, sweep_motion=False, fmt="kitti")
    out = work / f"store-{sensor}-{seed}-{frames}-{width}"
    if not (out / "manifest.json").exists():
        s = get_sensor(sensor).with_projection("uniform").with_resolution(W=width)
        preprocess_input(raw / "sequences" / "00", out, sensor=s, workers=1, force=True, poses="dataset")
    return SequenceStore(out)


def gt_labels(store: SequenceStore, t: int) -> np.ndarray:
    """Scan t's raw ground-truth labels (int64); the simulator always writes them."""
    raw = store.labels(t)
    if raw is None:
        raise SystemExit(f"{store.root} has no ground-truth labels")
    return raw.astype(np.int64)


def missed_views(store: SequenceStore, det: GeometricDetector, near: float) -> list[tuple[int, int]]:
    """(scan, instance) of the moving objects nearer than ``near`` metres that the detector misses whole."""
    out = []
    for t in range(len(store)):
        moving = det.detect(t).moving
        raw = gt_labels(store, t)
        gt = to_mos(raw) == MOS_MOVING
        r = np.linalg.norm(store.points(t)[:, :3], axis=1)
        for k in np.unique((raw >> 16)[gt]):
            m = gt & ((raw >> 16) == k)
            if np.median(r[m]) < near and moving[m].mean() < 0.1:
                out.append((t, int(k)))
    return out


def per_offset(store: SequenceStore, det: GeometricDetector, t: int, m: np.ndarray) -> str:
    """FREE / HIT answers of each neighbouring scan for the points ``m`` of scan t, as '+k:free/hit'."""
    xyz, _, _, _, _, active, _, normals = det._scan_inputs(t)
    offsets, states = det.states(t, xyz, normals, active)
    s = states[:, m]
    return " ".join(f"{o:+d}:{int((s[k] == FREE).sum())}/{int((s[k] == HIT).sum())}" for k, o in enumerate(offsets))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensor", default="hdl64e-beams")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--range", type=float, default=10.0, help="object views nearer than this (metres)")
    ap.add_argument("--variants", nargs="*", default=VARIANTS)
    ap.add_argument("--work", type=Path, default=Path("/tmp/sgmos-diagnose-close"))
    a = ap.parse_args()
    store = store_for(a.work, a.sensor, a.seed, a.frames, a.width)
    base = GeometricDetector(store, GeometricParams())
    views = missed_views(store, base, a.range)
    print(f"{len(views)} object views nearer than {a.range:g} m missed whole")
    dets = {"as it is": base} | {
        v: GeometricDetector(store, GeometricParams(**parse_overrides(v.split()))) for v in a.variants
    }
    for t, k in views:
        raw = gt_labels(store, t)
        m = (to_mos(raw) == MOS_MOVING) & ((raw >> 16) == k)
        c = store.points(t)[m, :3].mean(axis=0)
        name = RAW_NAMES.get(int(raw[m][0] & 0xFFFF), "?")
        print(f"\nscan {t}, object {k} ({name}, {int(m.sum())} points, centre {np.round(c, 1)} m in the sensor frame)")
        for label, det in dets.items():
            recall = det.detect(t).moving[m].mean()
            print(f"  {label:28s} recall {recall:.2f}  FREE/HIT per neighbour: {per_offset(store, det, t, m)}")


if __name__ == "__main__":
    main()
