"""Digests of the outputs of a fixed set of runs, for refactors that must not change behaviour.

Runs the CLI only (its options are the stable interface), so the same script judges the code before and after a
change of layout: every input kind (simulated KITTI folder and MCAP, ROS 2 and ROS 1 bags exported from a store,
the real KITTI scans when ``SGMOS_TEST_DATA`` or ``../shared/data`` is there), the geometric and network methods,
and maps at voxel 0.1 and raw. Prints, or writes with ``--json-out``, the sha256 of every file they wrote.

Two things differ between any two runs and are taken out: JSON files are hashed with the work folder written as
``$WORK`` and without their ``created`` time (and the digests that hash the folder); KISS-ICP's poses vary in the
last bits from run to run (its threaded sums), so pose files are also kept as arrays and compared to 1e-9 m.

    python benchmarks/output_digests.py --work /tmp/digests --json-out before.json
    python benchmarks/output_digests.py --work /tmp/digests --compare before.json     # exit 1 on any difference
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _real_kitti() -> Path | None:
    base = Path(os.environ.get("SGMOS_TEST_DATA", ROOT.parent / "shared" / "data"))
    path = base / "semantickitti-00-real"
    return path if path.is_dir() else None


def _cli(*args: str | Path) -> None:
    cmd = [sys.executable, "-m", "sgmos_tools.cli.main", *map(str, args)]
    print("+ sgmos-tools", *map(str, args), flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


def run_all(work: Path) -> None:
    """The fixed set of runs; each writes under ``work``."""
    sim = work / "sim"
    _cli("simulate", sim, "--frames", "10", "--seed", "5", "--sensor", "hdl64-512", "--format", "both")
    _cli("preprocess", sim, "--out", work / "kitti-store", "--sensor", "hdl64-512")
    _cli("preprocess", sim / "sim.mcap", "--out", work / "mcap-store", "--sensor", "hdl64-512", "--poses", "kiss-icp")
    _cli("segment", work / "kitti-store", "--method", "geometric")
    _cli("segment", work / "mcap-store", "--model", "demo", "--save-prob")
    _cli("build-map", work / "kitti-store", "--drop-moving", "--out", work / "kitti-map.pcd")
    _cli("build-map", work / "mcap-store", "--drop-moving", "--voxel", "0", "--out", work / "mcap-map.ply")
    _cli("export", work / "kitti-store", "--format", "ros2-bag", "--out", work / "drive-ros2", "--no-map")
    _cli("export", work / "kitti-store", "--format", "ros1-bag", "--out", work / "drive.bag", "--no-map")
    _cli("preprocess", work / "drive-ros2", "--out", work / "ros2-store", "--sensor", "hdl64-512", "--topic", "/points")
    _cli("preprocess", work / "drive.bag", "--out", work / "ros1-store", "--sensor", "hdl64-512", "--topic", "/points")
    _cli("segment", work / "ros1-store", "--method", "geometric")
    _cli(
        "run",
        work / "drive-ros2",
        "--out",
        work / "ros2-run",
        "--sensor",
        "hdl64-512",
        "--topic",
        "/points",
        "--model",
        "demo",
    )
    real = _real_kitti()
    if real is not None:
        _cli("preprocess", real, "--out", work / "real-store", "--sensor", "hdl64")
        _cli("segment", work / "real-store", "--method", "geometric", "--save-prob")
        # the demo network's own resolution (64 x 512)
        _cli("preprocess", real, "--out", work / "real-store-512", "--sensor", "hdl64-512")
        _cli("segment", work / "real-store-512", "--model", "demo", "--save-prob")
        _cli("build-map", work / "real-store", "--drop-moving", "--out", work / "real-map.pcd")


RUN_KEYS = {"created", "params_digest", "store_digest"}  # a time, and hashes that include the work folder
POSES = ("poses.npy", "poses.txt", "poses.tum")


def _normalised_json(data: Any, work: str) -> Any:
    if isinstance(data, dict):
        return {k: _normalised_json(v, work) for k, v in data.items() if k not in RUN_KEYS}
    if isinstance(data, list):
        return [_normalised_json(v, work) for v in data]
    return data.replace(work, "$WORK") if isinstance(data, str) else data


def _poses(path: Path) -> list[float]:
    arr = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, ndmin=2)
    return [float(v) for v in np.asarray(arr, dtype=np.float64).ravel()]


def digests(work: Path) -> dict[str, Any]:
    """sha256 of every file below ``work`` by relative path (JSON normalised), plus the pose files' values."""
    out: dict[str, Any] = {}
    for path in sorted(work.rglob("*")):
        if not path.is_file():
            continue
        data = path.read_bytes()
        if path.suffix == ".json":
            norm = _normalised_json(json.loads(data), str(work))
            data = json.dumps(norm, sort_keys=True).encode()
        out[str(path.relative_to(work))] = hashlib.sha256(data).hexdigest()
        if path.name in POSES:
            out[f"{path.relative_to(work)}#values"] = _poses(path)
    return out


def compare(want: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """What differs: files by digest, except pose files whose values agree to 1e-9."""
    diff = []
    for key in sorted((set(want) | set(got)) - {k for k in set(want) | set(got) if k.endswith("#values")}):
        if want.get(key) == got.get(key):
            continue
        if key in want and key in got and Path(key).name in POSES:
            a, b = np.array(want[f"{key}#values"]), np.array(got[f"{key}#values"])
            if a.shape == b.shape and (gap := float(np.abs(a - b).max(initial=0.0))) <= 1e-9:
                print(f"poses agree to {gap:.1e}: {key}")
                continue
        diff.append(f"{key} ({'missing' if key not in got else 'new' if key not in want else 'changed'})")
    return diff


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, required=True, help="Scratch folder (emptied first).")
    ap.add_argument("--json-out", type=Path, help="Write the digests here.")
    ap.add_argument("--compare", type=Path, help="Digests to compare with; exit 1 on any difference.")
    args = ap.parse_args()
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    run_all(args.work)
    got = digests(args.work)
    if args.json_out:
        args.json_out.write_text(json.dumps(got, indent=1) + "\n")
    print(f"{sum(not k.endswith('#values') for k in got)} files")
    if args.compare:
        diff = compare(json.loads(args.compare.read_text()), got)
        for line in diff:
            print(f"differs: {line}")
        print(f"{len(diff)} of {sum(not k.endswith('#values') for k in got)} files differ")
        return 1 if diff else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
