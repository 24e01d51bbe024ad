"""ms per scan of each SG-MOS stage (semantic, ASA, MOS, kNN), of one free-space image (the ``free`` input), of
segment's pose refinement (one pair, and the normals it needs) and of an LMNet-style residual image, on real scans.

Uses frames 0 and 1 of the real KITTI scans in ../shared/data with their ground-truth relative pose, projected at
64 x 512 and 64 x 2048 (the paper's size), the published width-32 SalsaNext modules (random weights: timing does
not depend on them), batch 1, eval mode, no gradients. Each figure is the best (and the median) of ``--repeats`` runs
after ``--warmup`` runs; on CUDA every timed region ends with torch.cuda.synchronize().

    python benchmarks/bench_network.py                       # CPU, 2 threads, both sizes
    python benchmarks/bench_network.py --device cuda --json  # on a GPU machine
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sgmos_tools import get_sensor, project
from sgmos_tools.detect.normals import range_image_normals
from sgmos_tools.detect.pairs import REFINE_POINTS
from sgmos_tools.detect.refine import coarse_image, refine_pose
from sgmos_tools.geometry import relative_pose
from sgmos_tools.io.kitti import calib_tr, camera_to_lidar, read_bin, read_calib, read_poses
from sgmos_tools.models.asa import asa, asa_targets
from sgmos_tools.models.free_space import free_space_images
from sgmos_tools.models.knn import knn_vote
from sgmos_tools.models.knn_compiled import knn_vote_compiled
from sgmos_tools.models.sgmos import SGMOS
from sgmos_tools.projection.spherical import numpy_pixel
from sgmos_tools.sensors import Sensor

SEQ = Path(__file__).resolve().parents[2] / "shared" / "data" / "semantickitti-00-real" / "sequences" / "00"


def timed(fn: Callable[[], Any], device: torch.device, warmup: int, repeats: int) -> tuple[float, float, float]:
    """(best wall, median wall, best process CPU time) of fn() in ms. On a shared machine the best wall time is
    the figure least disturbed by other load; with one thread the CPU time is what an idle core would take."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    for _ in range(warmup):
        fn()
    sync()
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        sync()
        wall.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.process_time() - c) * 1e3)
    return min(wall), statistics.median(wall), min(cpu)


def lmnet_residual(points_cur: np.ndarray, points_prev: np.ndarray, T_prev_to_cur: np.ndarray, s: Sensor) -> np.ndarray:
    """One LMNet residual image in numpy: the previous scan's points moved into the current frame, re-projected
    (nearest wins, by a descending-range argsort as in the public code) and compared with the current range image
    |r0 - r1->0| / r0. points_cur is the current scan's range image (range channel), precomputed as in LMNet."""
    p = points_prev[:, :3].astype(np.float64) @ T_prev_to_cur[:3, :3].T + T_prev_to_cur[:3, 3]
    r, row, col, ok = numpy_pixel()(
        p[:, 0], p[:, 1], p[:, 2], s.fov_up_rad, s.fov_down_rad, s.H, s.W, s.min_range, s.max_range
    )
    idx = np.nonzero(ok)[0]
    order = idx[np.argsort(-r[idx], kind="stable")]
    prev = np.full((s.H, s.W), -1.0, dtype=np.float32)
    prev[row[order].astype(np.int64), col[order].astype(np.int64)] = r[order]
    cur = points_cur
    both = (cur > 0) & (prev > 0)
    res = np.zeros_like(cur)
    res[both] = np.abs(cur[both] - prev[both]) / cur[both]
    return res


def bench_size(W: int, device: torch.device, warmup: int, repeats: int, width: int) -> dict[str, Any]:
    sensor = get_sensor("hdl64").with_resolution(64, W)
    pts = [read_bin(SEQ / "velodyne" / f"{i:06d}.bin") for i in (0, 1)]
    proj = [project(p, sensor) for p in pts]
    poses = camera_to_lidar(read_poses(SEQ / "poses.txt"), calib_tr(read_calib(SEQ / "calib.txt")))
    T10 = relative_pose(poses[0], poses[1])
    torch.manual_seed(0)
    model = SGMOS(sensor, 2, width=width).to(device).eval()
    ranges = torch.from_numpy(np.stack([p.image for p in proj]))[None].to(device)
    rel = torch.from_numpy(T10)[None, None].to(device)
    out: dict[str, Any] = {"H": 64, "W": W, "device": str(device), "threads": torch.get_num_threads(),
                           "loadavg_1min": os.getloadavg()[0]}  # fmt: skip
    with torch.no_grad():
        x0 = model.normalise(ranges[:, 0])
        out["semantic_ms"] = timed(lambda: model.semantic(x0), device, warmup, repeats)
        feats = model.semantic_features(ranges)
        prev = ranges[:, 1]
        valid = prev[:, 0] > 0
        out["asa_ms"] = timed(lambda: asa(feats[:, 1], prev[:, 1:4], valid, rel[:, 0], sensor), device, warmup, repeats)
        if device.type == "cpu":  # the default above is the compiled form there; the torch form beside it
            f1, xyz1, T = feats[:, 1], prev[:, 1:4], rel[:, 0]
            out["asa_torch_ms"] = timed(
                lambda: asa(f1, xyz1, valid, T, sensor, compiled=False), device, warmup, repeats
            )
        out["free_space_ms"] = timed(lambda: free_space_images(ranges, rel, 1, sensor), device, warmup, repeats)
        mos_in = model.mos_input(ranges, rel)
        out["mos_ms"] = timed(lambda: model.mos(mos_in), device, warmup, repeats)
        probs = model(ranges, rel)
        pred = probs[0].argmax(0)
        row = torch.from_numpy(proj[0].row.astype(np.int64)).to(device)
        col = torch.from_numpy(proj[0].col.astype(np.int64)).to(device)
        pr = torch.from_numpy(np.linalg.norm(pts[0][:, :3].astype(np.float64), axis=1).astype(np.float32)).to(device)
        rimg = ranges[0, 0, 0]
        out["knn_ms"] = timed(lambda: knn_vote(rimg, pred, pr, row, col), device, warmup, repeats)
        if device.type == "cpu":  # the compiled vote segment uses on a CPU
            args = (rimg.numpy(), probs[0].numpy(), pr.numpy(), row.numpy(), col.numpy())
            out["knn_compiled_ms"] = timed(lambda: knn_vote_compiled(*args), device, warmup, repeats)
        out["network_total_ms"] = timed(lambda: model(ranges, rel), device, max(1, warmup // 2), repeats)
        if device.type != "cpu":  # the determinism claim: the device gives the CPU's ASA targets and kNN votes
            on_dev = asa_targets(prev[:, 1:4], valid, rel[:, 0], sensor).cpu()
            on_cpu = asa_targets(prev[:, 1:4].cpu(), valid.cpu(), rel[:, 0].cpu(), sensor)
            out["asa_targets_equal_cpu"] = bool(torch.equal(on_dev, on_cpu))
            out["asa_targets_differing"] = int((on_dev != on_cpu).sum())
            votes = knn_vote(rimg.cpu(), pred.cpu(), pr.cpu(), row.cpu(), col.cpu())
            out["knn_equal_cpu"] = bool(torch.equal(knn_vote(rimg, pred, pr, row, col).cpu(), votes))
    out["points"] = int(pts[0].shape[0])
    cur_range = proj[0].image[0]
    out["lmnet_residual_numpy_ms"] = timed(lambda: lmnet_residual(cur_range, pts[1], T10, sensor), torch.device("cpu"),
                                           warmup, repeats)  # fmt: skip
    # segment's pose refinement (detect/pairs.py): per new scan, its coarse image's normals and one ICP per
    # adjacent scan (the demo: 3); one pair here, on the CPU like segment
    img1, s1 = coarse_image(proj[1].image, sensor)
    normals1 = range_image_normals(img1)
    sample0 = pts[0][:: max(1, len(pts[0]) // REFINE_POINTS), :3].astype(np.float64)
    out["pose_refine_pair_ms"] = timed(lambda: refine_pose(sample0, T10, img1, normals1, s1), torch.device("cpu"),
                                       warmup, repeats)  # fmt: skip
    out["normals_ms"] = timed(lambda: range_image_normals(img1), torch.device("cpu"), warmup, repeats)
    out["semantic_runs_per_scan"] = 2
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (this project's runners have 2 cores)")
    ap.add_argument("--widths", type=int, nargs="+", default=[512, 2048], help="image widths (64 rows)")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--net-width", type=int, default=32, help="SalsaNext width (published: 32)")
    ap.add_argument("--json", action="store_true", help="one JSON line per size instead of a table")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    rows = [bench_size(W, device, args.warmup, args.repeats, args.net_width) for W in args.widths]
    if args.json:
        for r in rows:
            print(json.dumps(r))
        return
    keys = ["semantic_ms", "asa_ms", "asa_torch_ms", "free_space_ms", "pose_refine_pair_ms", "normals_ms", "mos_ms",
            "knn_ms", "knn_compiled_ms", "network_total_ms", "lmnet_residual_numpy_ms"]  # fmt: skip
    keys = [k for k in keys if all(k in r for r in rows)]  # the torch / compiled pairs exist on the CPU only
    head = f"device {device}, {args.threads} threads, width {args.net_width}, {args.repeats} runs"
    print(head + " (ms: best wall / median wall / best process CPU)")
    print("| image | " + " | ".join(k.removesuffix("_ms") for k in keys) + " | load |")
    print("|---|" + "---:|" * (len(keys) + 1))
    for r in rows:
        cells = " | ".join(f"{r[k][0]:.0f} / {r[k][1]:.0f} / {r[k][2]:.0f}" for k in keys)
        print(f"| {r['H']}x{r['W']} | {cells} | {r['loadavg_1min']:.1f} |")
    for r in rows:
        if "asa_targets_equal_cpu" in r:
            print(f"{r['H']}x{r['W']}: ASA targets equal to the CPU's: {r['asa_targets_equal_cpu']} "
                  f"({r['asa_targets_differing']} differ); kNN votes equal: {r['knn_equal_cpu']}")  # fmt: skip


if __name__ == "__main__":
    main()
