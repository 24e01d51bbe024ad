"""How close KISS-ICP-deskewed scans come to the skew-free truth (preprocess --poses kiss-icp, issue 10 item 4).

The simulator fires a rolling-shutter drive (noise off); preprocess registers each scan with KISS-ICP and
deskews it into the frame of its last firing. The truth of every point is the same surface point in the sensor
frame of that instant, from the scene's own ego poses at each firing. Prints, per scan, the mean distance to the
truth of the raw and of the deskewed points, then the means and their ratio.

    python benchmarks/measure_kiss_deskew.py --sensor hdl64e-beams --seed 5 --frames 20
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from sgmos_tools import get_sensor
from sgmos_tools.geometry import invert
from sgmos_tools.io.source import Scan
from sgmos_tools.pipelines.preprocess import preprocess_source
from sgmos_tools.sim import Simulator, build_scene
from sgmos_tools.sim.lidar import Noise


class FrameSource:
    """Rendered frames as a scan source (times relative to each stamp)."""

    kind = "sim-frames"
    has_labels = False
    points_ref = None

    def __init__(self, path: Path, frames: list) -> None:
        self.path, self.frames = path, frames

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self):
        for i, f in enumerate(self.frames):
            yield Scan(f"{i:06d}", f.points, f.stamp, point_times=f.point_times)

    def dataset_poses(self) -> None:
        return None

    def describe(self) -> dict:
        return {"kind": self.kind}


def skew_free(scene, f, reference: float) -> np.ndarray:
    """The points of frame ``f`` in the sensor frame at ``f.stamp + reference``."""
    Ts = scene.ego_pose(f.stamp + f.point_times)
    ref = invert(scene.ego_pose(np.array([f.stamp + reference]))[0])
    p = np.concatenate([f.points[:, :3].astype(np.float64), np.ones((f.points.shape[0], 1))], axis=1)
    return (ref @ np.einsum("nij,nj->ni", Ts, p).T).T[:, :3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sensor", default="hdl64e-beams")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--frames", type=int, default=20)
    a = ap.parse_args()
    scene = build_scene(a.seed, duration=a.frames / 10.0)
    sim = Simulator(scene, a.sensor, noise=Noise.off())
    frames = [sim.render_frame(i) for i in range(a.frames)]
    with tempfile.TemporaryDirectory() as tmp:
        res = preprocess_source(FrameSource(Path(tmp), frames), Path(tmp) / "store", get_sensor(a.sensor),
                                poses="kiss-icp", workers=1)  # fmt: skip
        raw, got = [], []
        for i, f in enumerate(frames):
            truth = skew_free(scene, f, float(f.point_times.max()))
            raw.append(float(np.linalg.norm(f.points[:, :3] - truth, axis=1).mean()))
            got.append(float(np.linalg.norm(res.store.points(i)[:, :3] - truth, axis=1).mean()))
            print(f"scan {i}: raw {raw[-1]:.4f} m, deskewed {got[-1]:.4f} m", flush=True)
    r, g = np.array(raw), np.array(got)
    print(json.dumps({"sensor": a.sensor, "seed": a.seed, "frames": a.frames, "raw_mean_m": round(r.mean(), 4),
                      "deskewed_mean_m": round(g.mean(), 4), "ratio": round(g.mean() / r.mean(), 3),
                      "worst_scan_ratio": round(float((g / r).max()), 3)}))  # fmt: skip


if __name__ == "__main__":
    main()
