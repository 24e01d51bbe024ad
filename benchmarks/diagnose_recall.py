"""Which moving points the geometric method misses on a table-fired sensor: recall by range, elevation and height,
by whether the point won its pixel, and how many missed points sit on objects without a single point voted moving.

Simulates one sequence firing the sensor's beam table (one pose per scan), preprocesses it at the table's uniform
image (``--width`` columns, like bench_sensors.py) with the dataset's poses and runs the detector in-process
(``--geo key=value`` overrides). The tuning figures of detector version 7 (docs/sensors.md) come from

    python benchmarks/diagnose_recall.py --sensor vlp32c-beams --seed 0 --frames 20
    python benchmarks/diagnose_recall.py --sensor hdl64e-beams --seed 0 --frames 20 --geo grow_radius=0 dense_columns=0

(the second form: version 6's rules). Tuning data only: do not point it at a seed or sensor you report.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sgmos_tools import get_sensor
from sgmos_tools.detect import GeometricDetector, GeometricParams, parse_overrides
from sgmos_tools.labels import MOS_MOVING, to_mos
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.sim.writer import write_sequence
from sgmos_tools.store import SequenceStore


def _bins(label: str, key: np.ndarray, hit: np.ndarray, edges: list[float]) -> None:
    print(label)
    b = np.digitize(key, edges)
    for k in np.unique(b):
        lo = edges[k - 1] if k > 0 else "-inf"
        hi = edges[k] if k < len(edges) else "inf"
        print(f"  {lo} .. {hi}: {int((b == k).sum())} points, recall {hit[b == k].mean():.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensor", default="vlp32c-beams")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--geo", nargs="*", default=[])
    ap.add_argument("--work", type=Path, default=Path("/tmp/sgmos-diagnose-recall"))
    a = ap.parse_args()
    raw = a.work / f"sim-{a.sensor}-{a.seed}-{a.frames}"
    if not (raw / "sequences" / "00").exists():
        write_sequence(raw, frames=a.frames, sensor=a.sensor, seed=a.seed, sweep_motion=False, fmt="kitti")
    out = a.work / f"store-{a.sensor}-{a.seed}-{a.frames}"
    found = sorted(out.glob("**/manifest.json"))
    if not found:
        sensor = get_sensor(a.sensor).with_projection("uniform").with_resolution(W=a.width)
        preprocess_input(raw / "sequences" / "00", out, sensor=sensor, workers=1, force=True, poses="dataset")
        found = sorted(out.glob("**/manifest.json"))
    store = SequenceStore(found[0].parent)
    det = GeometricDetector(store, GeometricParams(**parse_overrides(a.geo)))
    tp = fn = fp = 0
    pts, objects = [], []  # per moving point: found, range, elevation, z, won its pixel; per object view
    for t in range(len(store)):
        d = det.detect(t)
        raw_labels = store.labels(t).astype(np.int64)
        gt = to_mos(raw_labels) == MOS_MOVING
        pred = d.moving
        tp, fn, fp = tp + int((gt & pred).sum()), fn + int((gt & ~pred).sum()), fp + int((~gt & pred).sum())
        xyz = store.points(t)[:, :3]
        r = np.linalg.norm(xyz, axis=1)
        won = np.zeros(r.size, dtype=bool)
        idx = store.index_map(t)
        won[idx[idx >= 0]] = True
        el = np.degrees(np.arcsin(xyz[:, 2] / np.maximum(r, 1e-6)))
        inst = raw_labels >> 16
        for k in np.unique(inst[gt]):
            m = gt & (inst == k)
            objects.append((int(m.sum()), int((m & pred).sum())))
        pts.append(np.c_[pred[gt], r[gt], el[gt], xyz[gt, 2], won[gt]])
    print(json.dumps({"iou": tp / max(tp + fn + fp, 1), "precision": tp / max(tp + fp, 1),
                      "recall": tp / max(tp + fn, 1), "params": parse_overrides(a.geo)}))  # fmt: skip
    p = np.concatenate(pts)
    hit = p[:, 0] > 0
    _bins("range (m)", p[:, 1], hit, [5, 10, 20, 30, 50])
    _bins("elevation (deg)", p[:, 2], hit, [-20, -10, -5, -2, 0, 2])
    _bins("z (m, sensor frame)", p[:, 3], hit, [-1.5, -1.2, -0.8, 0, 1])
    print(f"won their pixel: {p[:, 4].mean():.3f}; recall of winners {hit[p[:, 4] > 0].mean():.3f}, "
          f"of the others {hit[p[:, 4] == 0].mean():.3f}")  # fmt: skip
    o = np.asarray(objects)
    none = o[:, 1] == 0
    missed = (o[:, 0] - o[:, 1]).sum()
    print(f"object views {len(o)}, {int(none.sum())} without a point voted moving, holding "
          f"{o[none, 0].sum() / max(missed, 1):.3f} of the missed points")  # fmt: skip


if __name__ == "__main__":
    main()
