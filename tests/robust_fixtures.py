"""Bad inputs as real logs and folders contain them, and the CLI run in a subprocess (so a native abort shows).

Scenes come from :func:`logs_fixtures.spinning_cloud` (a 16-beam sensor in a room), small enough that a whole
``preprocess`` / ``run`` through the CLI takes a few seconds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from logs_fixtures import T0, spinning_cloud

from sgmos_tools.io.kitti import write_bin
from sgmos_tools.io.logs.mcap import McapScanWriter
from sgmos_tools.io.ros.pointcloud2 import pack_cloud

SENSOR = "vlp16"
COLUMNS = 360  # 16 x 360 = 5,760 points a scan


@dataclass
class Cli:
    """What a CLI subprocess did: exit status (negative: killed by that signal), stdout, stderr."""

    rc: int
    out: str
    err: str

    @property
    def signal(self) -> str | None:
        return signal.Signals(-self.rc).name if self.rc < 0 else None


def cli(*args: str | Path, timeout: float = 300) -> Cli:
    """``sgmos-tools ARGS`` in a fresh interpreter; no progress bars, wide console so a line stays one line."""
    env = {**os.environ, "COLUMNS": "400", "NO_COLOR": "1"}
    p = subprocess.run(
        [sys.executable, "-m", "sgmos_tools.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )
    return Cli(p.returncode, p.stdout, p.stderr)


def room_scan(i: int, columns: int = COLUMNS) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) float32 points of scan ``i`` and their sweep times (s, 0..0.1), the sensor 0.3 m further each scan."""
    pts, _ring, sweep = spinning_cloud(16, columns, seed=i)
    pts = pts.copy()
    pts[:, 0] -= 0.3 * i  # the walls come closer: the sensor drives along x
    return pts, sweep


def write_mcap(path: Path, scans: list[dict[str, np.ndarray]], *, dt: float = 0.1) -> Path:
    """A ROS 2 MCAP log of PointCloud2 messages, one per dict of named columns (any layout pack_cloud makes)."""
    with McapScanWriter(path) as w:
        for i, cols in enumerate(scans):
            w.write_cloud(pack_cloud(cols), T0 + dt * i)
    return path


def xyzi(points: np.ndarray) -> dict[str, np.ndarray]:
    return {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2], "intensity": points[:, 3]}


def constant_time_log(path: Path, n: int = 12) -> Path:
    """The issue's log: float32 x, y, z, intensity and a per-point ``time`` field that is present but all zero."""
    scans = []
    for i in range(n):
        pts, _ = room_scan(i)
        scans.append({**xyzi(pts), "time": np.zeros(pts.shape[0], dtype=np.float32)})
    return write_mcap(path, scans)


def kitti_folder(root: Path, scans: list[np.ndarray]) -> Path:
    """A KITTI sequence folder ``root/velodyne/NNNNNN.bin`` (no poses: KISS-ICP runs)."""
    for i, pts in enumerate(scans):
        write_bin(root / "velodyne" / f"{i:06d}.bin", np.asarray(pts, dtype=np.float32).reshape(-1, 4))
    return root


def is_one_line_error(r: Cli, *names: str) -> bool:
    """Exit 2 with one 'error:' line on stderr that names each of ``names``, and no traceback."""
    lines = [ln for ln in r.err.strip().splitlines() if ln.strip()]
    return (
        r.rc == 2
        and len(lines) == 1
        and lines[0].startswith("error:")
        and all(n in lines[0] for n in names)
        and "Traceback" not in r.err + r.out
    )


def degenerate_scans(n: int = 10) -> tuple[list[np.ndarray], dict[int, str]]:
    """Room scans with the issue's bad scans put in, and what each bad one is."""
    scans = [room_scan(i)[0] for i in range(n)]
    scans[2] = np.zeros((0, 4), np.float32)  # a 0-byte .bin
    scans[3] = scans[3][:5]  # 5 points
    scans[4] = np.zeros((120_000, 4), np.float32)  # 120,000 points at (0, 0, 0)
    s = scans[5].copy()
    s[::7, 0], s[1::7, 1], s[2::7, 3] = np.nan, np.inf, np.nan  # NaN / Inf coordinates and intensity
    scans[5] = s
    s = scans[6].copy()
    s[:100, :3] = 3e38  # 100 points at 3e38 m
    scans[6] = s
    scans[7] = np.tile(np.array([[5.0, 5.0, 1.0, 0.5]], np.float32), (120_000, 1))  # one point repeated
    what = {2: "empty", 3: "5 points", 4: "all at the origin", 5: "NaN/Inf", 6: "3e38 m", 7: "one point repeated"}
    return scans, what


def write_labels(root: Path, scans: list[np.ndarray]) -> None:
    """Ground truth for every scan: moving (252) where x > 5 m, road (40) elsewhere (NaN x counts as road)."""
    from sgmos_tools.io.kitti import write_label

    for i, pts in enumerate(scans):
        with np.errstate(invalid="ignore"):
            write_label(root / "labels" / f"{i:06d}.label", np.where(pts[:, 0] > 5, 252, 40).astype(np.uint32))
