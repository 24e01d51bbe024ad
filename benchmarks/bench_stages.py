"""Time of the slow stages on one sequence, and the ratios the README states, all measured in one run.

On a simulated 64 x 2048 (hdl64) SemanticKITTI-layout sequence of a seed no setting was tuned on (default 31, 80
scans), in this process, one after the other: preprocess with dataset poses (no odometry), with dataset poses and
``--drift --drift-uncorrected`` (the former default: two KISS-ICP runs), with ``--poses kiss-icp`` (one run);
geometric segment on the KISS-ICP store; build-map ``--voxel 0`` from the ground truth and evaluate-map on it;
then network segment with the demo checkpoint on ``--net-frames`` scans of the same seed at its sensor (64 x 512,
one torch thread, at batch 1 and at segment's default batch 4): the old path (recompute, torch forms of the kNN
vote and ASA) against feature reuse and the compiled forms (bench_segment_reuse.measure_arms). Wall and process
CPU seconds (all threads) per stage, and the CPU seconds the hypervisor stole from the machine meanwhile
(``steal_s``: where it is large, the host was busy and the stage's wall time is not comparable); every output is
written afresh in ``--work``.

    python benchmarks/bench_stages.py --work out/bench-stages --seed 31 --frames 80
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def timed(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """(result, wall s, process CPU s) of fn()."""
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def steal_s() -> float:
    """CPU seconds the hypervisor has taken from this virtual machine since boot, all cores (Linux /proc/stat;
    0 elsewhere): a stage that ran while the host was busy shows it here, and its wall time is not comparable."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def main() -> None:
    from sgmos_tools.pipelines.build_map import build_map
    from sgmos_tools.pipelines.evaluate_map import evaluate_map
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.pipelines.segment_geometric import segment_geometric
    from sgmos_tools.sim.writer import make_sequence

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--sensor", default="hdl64")
    ap.add_argument("--net-frames", type=int, default=12, help="scans of the network arms (0: skip them)")
    ap.add_argument("--net-batches", type=int, nargs="+", default=[1, 4],
                    help="network batch sizes to time the arms at (4: segment's default)")  # fmt: skip
    ap.add_argument(
        "--no-warm-up",
        dest="warm_up",
        action="store_false",
        help="time the first run after a change too (numba compiles its kernels in the stages)",
    )
    a = ap.parse_args()
    if a.warm_up:  # every stage once on four scans, untimed: kernels compile (or load from numba's cache) here
        shutil.rmtree(a.work / "warm", ignore_errors=True)
        small = make_sequence(a.work / "warm" / "raw", frames=4, sensor=a.sensor, seed=a.seed)
        for poses in ("dataset", "kiss-icp"):
            warm = preprocess_input(small, a.work / "warm" / poses, poses=poses, sensor=a.sensor)[0].store
        segment_geometric(warm, a.work / "warm" / "pred", force=True)
        build_map(warm, a.work / "warm" / "map.ply", drop_moving=True, labels="ground-truth", voxel=0.0)
        evaluate_map(a.work / "warm" / "map.ply", warm)
        shutil.rmtree(a.work / "warm")
    raw = make_sequence(a.work / "raw", frames=a.frames, sensor=a.sensor, seed=a.seed)
    rows: dict[str, dict[str, float]] = {}

    def stage(name: str, fn: Callable[[], Any]) -> Any:
        s0 = steal_s()
        out, wall, cpu = timed(fn)
        rows[name] = {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "steal_s": round(steal_s() - s0, 2)}
        print(name, rows[name], flush=True)
        return out

    def fresh(p: Path) -> Path:
        shutil.rmtree(p, ignore_errors=True)
        return p

    kw = {"sensor": a.sensor}
    stage("preprocess dataset", lambda: preprocess_input(raw, fresh(a.work / "ds"), poses="dataset", **kw))
    stage(
        "preprocess dataset --drift --drift-uncorrected",
        lambda: preprocess_input(raw, fresh(a.work / "dd"), poses="dataset", report_drift=True,
                                 drift_uncorrected=True, **kw),
    )  # fmt: skip
    store = stage("preprocess kiss-icp", lambda: preprocess_input(raw, fresh(a.work / "ki"), poses="kiss-icp", **kw))
    store = store[0].store
    stage("segment geometric", lambda: segment_geometric(store, fresh(a.work / "pred")))
    m = fresh(a.work / "map") / "map.ply"
    stage("build-map --voxel 0", lambda: build_map(store, m, drop_moving=True, labels="ground-truth", voxel=0.0))
    scores = stage("evaluate-map", lambda: evaluate_map(m, store))
    k, g = rows["preprocess kiss-icp"], rows["segment geometric"]
    b, e = rows["build-map --voxel 0"], rows["evaluate-map"]
    d, dd = rows["preprocess dataset"], rows["preprocess dataset --drift --drift-uncorrected"]
    ratios = {
        "geometric / preprocess kiss-icp (wall)": round(g["wall_s"] / k["wall_s"], 2),
        "geometric / preprocess kiss-icp (cpu)": round(g["cpu_s"] / k["cpu_s"], 2),
        "evaluate-map / build-map (wall)": round(e["wall_s"] / b["wall_s"], 2),
        "evaluate-map / build-map (cpu)": round(e["cpu_s"] / b["cpu_s"], 2),
        "preprocess dataset scans/s (wall)": round(a.frames / d["wall_s"], 1),
        "preprocess dataset with both drift runs scans/s (wall)": round(a.frames / dd["wall_s"], 1),
    }
    net: dict[str, Any] = {}
    if a.net_frames:  # network segment with the demo checkpoint (its sensor, 64 x 512) on the same seed
        import torch
        from bench_segment_reuse import measure_arms

        from sgmos_tools.models.checkpoint import load_checkpoint
        from sgmos_tools.training.demo import demo_checkpoint
        from sgmos_tools.training.simdata import simulated_store

        torch.set_num_threads(1)
        model, _ = load_checkpoint(demo_checkpoint())
        net_store = simulated_store(fresh(a.work / "net"), seed=a.seed, frames=a.net_frames, sensor="hdl64-512")
        for batch in a.net_batches:
            net[f"batch {batch}"] = measure_arms(model, net_store, repeats=2, batch=batch)
            print(f"network segment, batch {batch}", net[f"batch {batch}"], flush=True)
    load = os.getloadavg()
    print(json.dumps({"seed": a.seed, "frames": a.frames, "sensor": a.sensor, "stages": rows, "ratios": ratios,
                      "map_SA_DA": [scores["SA"], scores["DA"]], "network_segment": net, "loadavg_end": load},
                     indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
