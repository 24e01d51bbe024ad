"""Every method across sensor models: the simulator fires each preset's beam table; one table row per sensor.

For each sensor (a ``*-beams`` preset) and seed: simulate a short drive, firing the beam table. ``--skew off``:
each scan from one pose (KITTI layout); ``--skew on``: rolling shutter, written as an MCAP log with per-point
times and the exact poses on /pose, which preprocess uses to deskew before projection (with ``dataset`` poses
the log's, with ``kiss-icp`` KISS-ICP's own motion estimate). ``--via-mcap`` writes the MCAP log with or without
skew (the sensor's driver fields: Ouster ``t`` uint32 ns, Velodyne ``time``, Hesai ``timestamp``, and ``ring``),
so the skew-free row goes through the same reader. Projection: the table's uniform
image at ``--width`` columns (the geometric method and the demo network read uniform images). Then:
the geometric method (moving IoU / precision / recall over all scans), the raw-resolution map without its
moving points (SA / DA / AA, 0.05 m rule, ``--dilate`` as ``run`` uses), the demo SG-MOS checkpoint (64-beam
sensors only, on the scans projected as it was trained: hdl64-512) and the fill / winning share of a fired scan
at the table's own columns in both modes.

Tuning and reporting are kept apart: max_view_change was chosen on real KITTI frame 0, the 3-D growing
(grow_radius, grow_radius_steps, static_from) and dense_columns on seed 0 of the HDL-64E and VLP-32C tables;
report with seeds and sensors not used for anything else (seed 7; say which in the README).

    python benchmarks/bench_sensors.py --sensors vlp16-beams vlp32c-beams --seeds 7 --frames 20 --poses dataset
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any

from bench_geometric import map_scores, score

from sgmos_tools import get_sensor
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.pipelines.segment_geometric import segment_geometric
from sgmos_tools.projection import project
from sgmos_tools.sim import Simulator, build_scene
from sgmos_tools.sim.writer import write_sequence

DEFAULT = ["hdl64e-beams", "vlp16-beams", "vlp32c-beams", "os1-128-beams", "pandar40p-beams"]


def fill_stats(name: str, seed: int) -> dict[str, float]:
    """Fill and winning share of one fired scan, in both modes at the table's own columns."""
    sim = Simulator(build_scene(seed, duration=0.3), name)
    f = sim.render_frame(1)
    out = {}
    for mode in ("beams", "uniform"):
        p = project(f.points, sim.sensor.with_projection(mode))
        out[f"fill_{mode}"] = float((p.index >= 0).mean())
        out[f"win_{mode}"] = float((p.index >= 0).sum() / max((p.row >= 0).sum(), 1))
    return out


def network_iou(src: Path, out_root: Path, beams: int, poses_kw: dict[str, Any]) -> float | None:
    """Moving IoU of the packaged demo checkpoint (a 64 x 512 hdl64-512 network) on the scans projected the way
    it was trained (the paper's uniform HDL-64 image); None for sensors without 64 beams."""
    if beams != 64:
        return None
    from sgmos_tools.pipelines.segment import segment_store
    from sgmos_tools.training.demo import demo_checkpoint

    (res,) = preprocess_input(src, out_root, sensor="hdl64-512", workers=1, force=True, **poses_kw)
    store = res.store
    out = store.root / "predictions-demo"
    shutil.rmtree(out, ignore_errors=True)
    try:
        segment_store(store, out, model_path=demo_checkpoint(), device="cpu")
    except Exception as e:  # a refused checkpoint (field of view) is a result to report, not a crash
        return f"refused: {e}".splitlines()[0]  # type: ignore[return-value]
    return float(score(store, out)["iou_moving"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensors", nargs="+", default=DEFAULT)
    ap.add_argument("--seeds", type=int, nargs="+", default=[7])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--poses", nargs="+", default=["dataset"])
    ap.add_argument("--skew", choices=["off", "on"], default="off")
    ap.add_argument("--via-mcap", action="store_true", help="Write and read an MCAP log even without skew.")
    ap.add_argument(
        "--deskew", choices=["auto", "off"], default="auto", help="preprocess --deskew (off: stored skewed)."
    )
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--dilate", type=float, default=0.3)
    ap.add_argument("--no-map", action="store_true")
    ap.add_argument("--only-network", action="store_true", help="Only the demo network's IoU (64-beam sensors).")
    ap.add_argument("--work", type=Path, default=Path("/tmp/sgmos-bench-sensors"))
    a = ap.parse_args()
    rows = []
    for name in a.sensors:
        sensor = get_sensor(name).with_projection("uniform").with_resolution(W=a.width)
        for seed in a.seeds:
            mcap = a.skew == "on" or a.via_mcap
            raw = a.work / f"sim-{name}-{seed}-{a.frames}-{a.skew}{'-mcap' if mcap else ''}"
            t0 = time.perf_counter()
            write_sequence(raw, frames=a.frames, sensor=name, seed=seed, sweep_motion=a.skew == "on",
                           fmt="mcap" if mcap else "kitti")  # fmt: skip
            sim_s = time.perf_counter() - t0
            src = raw / "sim.mcap" if mcap else raw / "sequences" / "00"
            for poses in a.poses:
                out = a.work / f"store-{name}-{seed}-{a.frames}-{a.skew}-{poses}-{a.width}{'-mcap' if mcap else ''}"
                out = out.with_name(out.name + ("-raw" if a.deskew == "off" else ""))
                kw = {"poses_topic": "/pose"} if (mcap and poses == "dataset") else {"poses": poses}
                if a.only_network:
                    net = network_iou(src, Path(f"{out}-net"), sensor.H, kw)
                    print(json.dumps({"sensor": name, "seed": seed, "poses": poses, "network_iou": net}), flush=True)
                    continue
                (res,) = preprocess_input(src, out, sensor=sensor, workers=1, force=True, deskew=a.deskew, **kw)
                store = res.store
                shutil.rmtree(store.predictions_dir, ignore_errors=True)
                t1 = time.perf_counter()
                geo = segment_geometric(store)
                row = {"sensor": name, "seed": seed, "poses": poses, "skew": a.skew, "image": f"{sensor.H}x{a.width}",
                       "via": "mcap" if mcap else "kitti", "deskew": a.deskew,
                       "deskewed": store.manifest.get("deskew", {}).get("scans", 0), "sim_s": round(sim_s, 1),
                       "geo_s_per_scan": round((time.perf_counter() - t1) / len(store), 2),
                       **score(store, geo.out_dir)}  # fmt: skip
                if not a.no_map:
                    row.update(map_scores(store, a.work, f"{name}-{seed}-{poses}", dilate=a.dilate))
                row["network_iou"] = network_iou(src, Path(f"{out}-net"), sensor.H, kw)
                row.update(fill_stats(name, seed))
                rows.append(row)
                print(json.dumps(row), flush=True)
    print("\n| sensor | seed | poses | skew | geometric IoU / P / R % | map SA / DA / AA | demo network IoU | "
          "fill beams / uniform | points winning a pixel beams / uniform |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        geo = f"{100 * r['iou_moving']:.1f} / {100 * r['precision']:.1f} / {100 * r['recall']:.1f}"
        mp = "-" if "AA" not in r else f"{r['SA']:.2f} / {r['DA']:.2f} / {r['AA']:.2f}"
        net = r["network_iou"]
        net = "n/a (64 x 512 network)" if net is None else (f"{100 * net:.1f} %" if isinstance(net, float) else net)
        print(f"| {r['sensor']} | {r['seed']} | {r['poses']} | {r['skew']} | {geo} | {mp} | {net} | "
              f"{100 * r['fill_beams']:.1f} / {100 * r['fill_uniform']:.1f} % | "
              f"{100 * r['win_beams']:.1f} / {100 * r['win_uniform']:.1f} % |")  # fmt: skip


if __name__ == "__main__":
    main()
