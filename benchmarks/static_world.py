"""The static-world check of every shipped checkpoint, beside the geometric method and the peer DUFOMap on the same
stores in the same run: the share of points called moving where nothing moves.

1. simulated: each ``--sensors`` beam table fired through the towns of ``--seeds`` (held out from training) with
   every actor frozen (``simulate --actors frozen``: the cars, cyclists and pedestrians of the scripted traffic
   parked or standing), preprocessed into the checkpoint's image with exact poses; every point called moving is
   wrong, and the parked-car share says whether a method calls cars moving for being cars;
2. real: the six KITTI 00 scans of ../shared/data with KITTI's poses and with KISS-ICP's (``preprocess --poses
   kiss-icp``, what `run` computes for a log without poses); frame 0's labelled static points called
   moving, by class, and the moving points found (88, a motorcyclist), at the checkpoint's resolution (the
   geometric method and DUFOMap at hdl64, 64 x 2048).

DUFOMap (the `peers` extra) runs as `segment --method dufomap` does, with d_p 1 (``--dufomap-dp``: better for it
than the paper's 2 on the tuning seed, see bench_peers.py) and one thread (reproducible labels).

    python benchmarks/static_world.py --json-out benchmarks/results/static-world.json

Writes JSON (one row per method and data set) and prints it; `benchmarks/readme_tables.py` renders the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from train_demo import fired_store

REPO = Path(__file__).resolve().parents[1]
SENSORS = ["hdl64e-beams", "vlp32c-beams", "os1-128-beams", "pandar40p-beams", "vlp16-beams", "os0-128-beams"]


MODEL_FREE = ("geometric", "dufomap")


def label_store(store: Any, out: Path, method: str, dufomap_dp: int = 1) -> None:
    """Predictions of ``method`` ('geometric', 'dufomap' or a checkpoint path) for every scan of ``store``."""
    from sgmos_tools.pipelines.segment import segment_store
    from sgmos_tools.pipelines.segment_geometric import segment_geometric

    if method == "geometric":
        segment_geometric(store, out, force=True)
    elif method == "dufomap":
        from sgmos_tools.pipelines.segment_dufomap import segment_dufomap

        segment_dufomap(store, out, force=True, threads=1, d_p=dufomap_dp)
    else:
        segment_store(store, out, model_path=method, device="cpu", force=True)


def count(store: Any, pred: Path, scans: list[int] | None = None) -> Any:
    from sgmos_tools.evaluation.by_class import ClassCounts
    from sgmos_tools.store.predictions import read_prediction

    c = ClassCounts()
    for i in range(len(store)) if scans is None else scans:
        gt = store.labels(i)
        if gt is not None:
            c.add(read_prediction(pred, store.names[i], expected=store.num_points(i)), gt)
    return c


def kitti_row(
    method: str, sensor: str, data: Path, work: Path, dufomap_dp: int, poses: str = "dataset"
) -> dict[str, Any] | None:
    """Frame 0 of the real KITTI scans with ``poses`` (dataset: KITTI's; kiss-icp): static points called moving (by
    class) and movers found."""
    import numpy as np

    from sgmos_tools.evaluation.by_class import ClassCounts
    from sgmos_tools.io.kitti import read_label
    from sgmos_tools.labels import MOS_MOVING, to_mos
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.store.predictions import read_prediction

    seq = data / "semantickitti-00-real" / "sequences" / "00"
    if not seq.is_dir():
        return None
    out = work / (f"kitti-{sensor}" if poses == "dataset" else f"kitti-{sensor}-{poses}")
    if not (out / "manifest.json").is_file():
        preprocess_input(seq, out, sensor=sensor, poses=poses, force=True)
    from sgmos_tools.store import open_store

    store = open_store(out)
    pred = work / f"pred-kitti-{Path(method).stem}-{sensor}-{poses}"
    label_store(store, pred, method, dufomap_dp)
    raw = read_label(seq / "labels" / "000000.label")  # only frame 0 is labelled, so the store holds no labels
    predicted = read_prediction(pred, store.names[0], expected=raw.size)
    c = ClassCounts()
    c.add(predicted, raw)
    gt = to_mos(raw)
    called = to_mos(predicted) == MOS_MOVING
    d = c.as_dict()
    d["movers_found"] = int(np.count_nonzero(called & (gt == MOS_MOVING)))
    d["movers"] = int(np.count_nonzero(gt == MOS_MOVING))
    which = "KITTI's poses" if poses == "dataset" else "KISS-ICP's poses"
    return {"data": f"real KITTI 00 frame 0 (6 scans, {which})", "sensor": sensor, **d}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=None, help="keep stores here (default: a temporary folder)")
    ap.add_argument("--checkpoints", nargs="+", default=["demo"], help="NAME=PATH or 'demo' (the packaged one)")
    ap.add_argument("--geometric", action=argparse.BooleanOptionalAction, default=True, help="the geometric method")
    ap.add_argument("--dufomap", action=argparse.BooleanOptionalAction, default=True, help="the peer DUFOMap")
    ap.add_argument("--dufomap-dp", type=int, default=1, help="DUFOMap's d_p (the paper's: 2)")
    ap.add_argument("--sensors", nargs="+", default=SENSORS)
    ap.add_argument("--seeds", type=int, nargs="+", default=[7, 21])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--sensor", default="hdl64-512", help="the image every simulated scan is projected into")
    ap.add_argument(
        "--data", type=Path, default=Path(os.environ.get("SGMOS_TEST_DATA", REPO.parent / "shared" / "data"))
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the network")
    ap.add_argument("--json-out", type=Path, default=None)
    a = ap.parse_args()

    import torch

    from sgmos_tools.training.demo import resolve_model

    torch.set_num_threads(a.threads)
    methods: dict[str, str] = {}
    for spec in a.checkpoints:
        name, _, path = spec.rpartition("=") if "=" in spec else (spec, "", spec)
        methods[name] = str(resolve_model(path))
    if a.geometric:
        methods["geometric"] = "geometric"
    if a.dufomap:
        methods["dufomap"] = "dufomap"
    tmp = tempfile.TemporaryDirectory() if a.work is None else None
    work = Path(tmp.name) if tmp is not None else a.work
    work.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for name, method in methods.items():
        from sgmos_tools.evaluation.by_class import ClassCounts

        pooled = ClassCounts()
        for fire in a.sensors:
            per = ClassCounts()
            for seed in a.seeds:
                store = fired_store(work, fire, seed, a.frames, a.sensor, "frozen")
                pred = work / f"pred-{name}-{fire}-{seed}"
                label_store(store, pred, method, a.dufomap_dp)
                per.merge(count(store, pred))
            pooled.merge(per)
            row = {"method": name, "data": f"simulated, nothing moving: {fire}", "sensor": a.sensor, **per.as_dict()}
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "classes"}), flush=True)
        rows.append({"method": name, "data": "simulated, nothing moving: pooled", "sensor": a.sensor,
                     **pooled.as_dict()})  # fmt: skip
        sensor = "hdl64" if method in MODEL_FREE else a.sensor
        for poses in ("dataset", "kiss-icp"):
            kitti = kitti_row(method, sensor, a.data, work, a.dufomap_dp, poses)
            if kitti is not None:
                rows.append({"method": name, **kitti})
                print(json.dumps({k: v for k, v in rows[-1].items() if k != "classes"}), flush=True)
    doc = {
        "command": "python benchmarks/static_world.py " + " ".join(sys.argv[1:]),
        "seeds": a.seeds,
        "frames": a.frames,
        "sensors": a.sensors,
        "checkpoints": {k: Path(v).name for k, v in methods.items() if v not in MODEL_FREE},
        "dufomap_dp": a.dufomap_dp if a.dufomap else None,
        "seconds": round(time.perf_counter() - t0),
        "rows": rows,
    }
    if a.json_out:
        a.json_out.parent.mkdir(parents=True, exist_ok=True)
        a.json_out.write_text(json.dumps(doc, indent=1) + "\n")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
