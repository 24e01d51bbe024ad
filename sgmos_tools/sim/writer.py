"""Writing simulated sequences: the SemanticKITTI layout (and an MCAP log), resumable and byte-deterministic.

``OUT/sequences/00/`` gets ``velodyne/NNNNNN.bin``, ``labels/NNNNNN.label``, ``poses.txt`` (left-camera frame,
KITTI convention: ``Tr @ T_lidar @ inv(Tr)``), ``calib.txt`` (P0..P3 of KITTI sequence 00 and a ``Tr`` whose
entries are exact binary fractions, so converting back with ``camera_to_lidar`` is exact to rounding),
``times.txt`` and ``sim.json`` (the parameters and a description of the scene).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..geometry.pose_noise import KITTI_GPS_INS, perturb_poses
from ..io.atomic import atomic_write_text
from ..io.kitti import lidar_to_camera, write_bin, write_calib, write_label, write_poses, write_times
from ..io.source import Scan
from ..sensors.model import Sensor
from ..sensors.presets import sensor_vendor
from .lidar import Noise, Simulator
from .motion_modes import ACTOR_MODES
from .scene import build_scene

SIM_FORMAT_VERSION = 1
# velodyne -> left camera: the axis permutation of the KITTI rig and a translation in exact binary fractions
TR = np.array(
    [
        [0.0, -1.0, 0.0, -0.00390625],
        [0.0, 0.0, -1.0, -0.078125],
        [1.0, 0.0, 0.0, -0.2734375],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
_P = np.array([[718.856, 0.0, 607.1928, 0.0], [0.0, 718.856, 185.2157, 0.0], [0.0, 0.0, 1.0, 0.0]])


def calib() -> dict[str, np.ndarray]:
    """calib.txt entries: KITTI-like projection matrices P0..P3 and the simulator's Tr."""
    out: dict[str, np.ndarray] = {}
    for k, tx in enumerate((0.0, -386.1448, 0.0, 0.0)):
        p = _P.copy()
        p[0, 3] = tx
        out[f"P{k}"] = p
    out["Tr"] = TR
    return out


def sim_params(sim: Simulator, frames: int) -> dict[str, Any]:
    """What decides the bytes of a simulated sequence (recorded in sim.json, checked on resume)."""
    return {
        "format": "sgmos-sim",
        "version": SIM_FORMAT_VERSION,
        "seed": sim.scene.seed,
        "frames": int(frames),
        "rate_hz": sim.rate,
        "sensor": sim.sensor.to_dict(),
        "noise": asdict(sim.noise),
        "sweep_motion": sim.sweep_motion,
        **({"firing": sim.firing} if sim.firing != "grid" else {}),  # grid sims keep their old parameters
        **({"actors": mode} if (mode := sim.scene.facts.get("actors_mode")) else {}),  # scripted ones too
    }


def check_params(path: Path, params: dict[str, Any], force: bool) -> bool:
    """True when ``path`` holds the same parameters (resume); error when different unless ``force``."""
    if not path.is_file():
        return False
    try:
        old = json.loads(path.read_text()).get("params")
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        old = None
    if old == params:
        return True
    if not force:
        raise ConfigError(f"{path.parent} holds a simulation with other parameters; use --force to overwrite it")
    return False


class KittiSequenceWriter:
    """Writes one scan at a time into ``OUT/sequences/00``; ``finish`` adds poses, calib, times, sim.json."""

    def __init__(
        self,
        out: str | Path,
        sim: Simulator,
        frames: int,
        *,
        force: bool = False,
        pose_noise: dict[str, Any] | None = None,
    ) -> None:
        self.dir = Path(out) / "sequences" / "00"
        self.params = recorded_params(sim, frames, pose_noise)
        self.resume = check_params(self.dir / "sim.json", self.params, force)
        (self.dir / "velodyne").mkdir(parents=True, exist_ok=True)
        (self.dir / "labels").mkdir(parents=True, exist_ok=True)
        if not self.resume:
            for sub, ext in (("velodyne", ".bin"), ("labels", ".label")):
                for f in (self.dir / sub).glob(f"*{ext}"):
                    f.unlink()
            # the parameters first, so that an interrupted run resumes; the scene follows when complete
            self._write_meta({"params": self.params, "complete": False})

    def _files(self, i: int) -> tuple[Path, Path]:
        return self.dir / "velodyne" / f"{i:06d}.bin", self.dir / "labels" / f"{i:06d}.label"

    def is_done(self, i: int) -> bool:
        return self.resume and all(f.is_file() for f in self._files(i))

    def write(self, i: int, points: np.ndarray, labels: np.ndarray) -> None:
        vel, lab = self._files(i)
        write_label(lab, labels)
        write_bin(vel, points)  # the scan last: a scan file means both are complete

    def finish(self, poses: np.ndarray, stamps: np.ndarray, scene: dict[str, Any]) -> Path:
        write_poses(self.dir / "poses.txt", lidar_to_camera(poses, TR))
        write_calib(self.dir / "calib.txt", calib())
        write_times(self.dir / "times.txt", stamps)
        self._write_meta({"params": self.params, "complete": True, "scene": scene})
        return self.dir

    def _write_meta(self, doc: dict[str, Any]) -> None:
        write_sim_json(self.dir / "sim.json", doc)


def recorded_params(sim: Simulator, frames: int, pose_noise: dict[str, Any] | None) -> dict[str, Any]:
    """`sim_params` plus the pose noise asked for: the ``params`` a sim.json records."""
    return {**sim_params(sim, frames), **({"pose_noise": pose_noise} if pose_noise is not None else {})}


def write_sim_json(path: Path, doc: dict[str, Any]) -> None:
    """Write a sim.json (atomically: a reader never sees half of one)."""
    atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def check_sequence_args(
    *, frames: int, fmt: str, rate: float, actors: str = "scripted", pose_noise_scale: float = 1.0
) -> None:
    """Refuse bad simulation options before any work starts."""
    if not np.isfinite(pose_noise_scale) or pose_noise_scale < 0:
        raise ConfigError(f"--pose-noise-scale must be a finite number >= 0, got {pose_noise_scale}")
    if actors not in ACTOR_MODES:
        raise ConfigError(f"--actors must be one of {', '.join(ACTOR_MODES)}, got {actors!r}")
    if fmt not in {"kitti", "mcap", "both"}:
        raise ConfigError(f"--format must be kitti, mcap or both, got {fmt!r}")
    if frames < 1:
        raise ConfigError("--frames must be at least 1")
    if rate <= 0:
        raise ConfigError("the scan rate must be positive")


def write_sequence(
    out: str | Path,
    *,
    frames: int,
    sensor: str = "hdl64",
    seed: int = 0,
    fmt: str = "kitti",
    rate: float = 10.0,
    noise: bool | Noise = True,
    sweep_motion: bool | None = None,
    firing: str = "auto",
    point_fields: str = "auto",
    force: bool = False,
    on_frame: Callable[[int], None] | None = None,
    actors: str = "scripted",
    pose_noise: int | None = None,
    pose_noise_scale: float = 1.0,
) -> dict[str, Any]:
    """Simulate ``frames`` scans and write them as ``fmt`` ('kitti', 'mcap' or 'both'); returns a summary.

    A rerun with the same parameters resumes (KITTI scans already written are skipped; the MCAP log is atomic and
    rewritten whole). ``point_fields``: the MCAP cloud's fields, 'auto' (the sensor's driver layout when its
    vendor is known, else 'generic'), 'generic' (float32 t, no ring), or 'velodyne' / 'ouster' / 'hesai'
    (io/point_layouts.py; such logs are stamped from LOG_EPOCH_S, as real logs carry UNIX times).
    ``actors``: 'scripted', 'frozen' (nothing moves: a static-world check) or 'mixed' (see sim/motion_modes.py).
    ``pose_noise``: a seed for GPS/INS-like error (geometry/pose_noise.py, KITTI-sized times ``pose_noise_scale``)
    on the poses written (poses.txt, /pose), as real ground truth carries; points and labels stay exact.
    """
    check_sequence_args(frames=frames, fmt=fmt, rate=rate, actors=actors, pose_noise_scale=pose_noise_scale)
    out = Path(out)
    scene = build_scene(seed, duration=frames / rate, actors=actors)
    noise_model = noise if isinstance(noise, Noise) else (Noise() if noise else Noise.off())
    sim = Simulator(scene, sensor, rate=rate, noise=noise_model, sweep_motion=sweep_motion, firing=firing)
    layout = mcap_layout(sim.sensor, point_fields)
    poses = np.stack([sim.pose(i) for i in range(frames)])
    stamps = np.asarray([sim.stamp(i) for i in range(frames)])
    noise_doc = None if pose_noise is None else {"seed": int(pose_noise), "scale": float(pose_noise_scale)}
    if pose_noise is not None:
        poses = perturb_poses(poses, KITTI_GPS_INS.scaled(pose_noise_scale), seed=pose_noise, times=stamps)
    kitti = None
    if fmt in {"kitti", "both"}:
        kitti = KittiSequenceWriter(out, sim, frames, force=force, pose_noise=noise_doc)
    mcap_path = out / "sim.mcap" if fmt in {"mcap", "both"} else None
    total_points, skipped = 0, 0
    with contextlib.ExitStack() as stack:
        mcap = stack.enter_context(_mcap_writer(mcap_path, layout)) if mcap_path is not None else None
        for i in range(frames):
            if kitti is not None and mcap is None and kitti.is_done(i):
                skipped += 1
            else:
                f = sim.render_frame(i)
                total_points += f.points.shape[0]
                if kitti is not None:
                    kitti.write(i, f.points, f.labels)
                if mcap is not None:
                    _write_mcap_frame(mcap, layout, sim, i, f, poses[i])
            if on_frame is not None:
                on_frame(i)
    summary = {
        "frames": frames,
        "points": total_points,
        "skipped": skipped,
        "scene": scene.describe(),
        "sequence": None,
        "mcap": str(mcap_path) if mcap_path is not None else None,
    }
    if kitti is not None:
        summary["sequence"] = str(kitti.finish(poses, stamps, scene.describe()))
    elif mcap_path is not None:
        # a log alone declares its sensor too (sensors/declared.py reads OUT/sim.json), so that `run drive.mcap`
        # projects with the table that fired it, not the hdl64 default; written once the log is complete
        doc = {"params": recorded_params(sim, frames, noise_doc), "complete": True, "scene": scene.describe(),
               "log": mcap_path.name}  # fmt: skip
        write_sim_json(out / "sim.json", doc)
    return summary


def mcap_layout(sensor: Sensor, point_fields: str = "auto") -> str:
    """The point layout of a simulated MCAP log (see :func:`write_sequence`); a driver layout needs beams."""
    from ..io.ros.point_layouts import LAYOUTS

    if point_fields == "auto":
        return sensor_vendor(sensor) or "generic"
    if point_fields not in LAYOUTS:
        raise ConfigError(f"point fields must be auto or one of {', '.join(LAYOUTS)}, got {point_fields!r}")
    if point_fields != "generic" and sensor.beams is None:
        raise ConfigError(f"{point_fields} point fields need a sensor with a beam table (rings), not {sensor.name!r}")
    return point_fields


def _write_mcap_frame(mcap: Any, layout: str, sim: Simulator, i: int, f: Any, pose: np.ndarray) -> None:
    """Frame ``f`` (scan ``i``) on the log with ``pose`` on /pose (``f.pose`` unless pose noise is asked for); a
    driver layout gets the driver's rings and the log's epoch."""
    from ..io.ros.point_layouts import LOG_EPOCH_S, driver_ring

    if layout == "generic":
        scan = Scan(f"{i:06d}", f.points, f.stamp, labels=f.labels, point_times=f.point_times)
    else:
        beams = sim.sensor.beams
        assert beams is not None  # mcap_layout gives a driver layout only to a sensor with a beam table
        ring = driver_ring(layout, f.ray % sim.sensor.H, beams)
        stamp = LOG_EPOCH_S + f.stamp
        scan = Scan(f"{i:06d}", f.points, stamp, labels=f.labels, point_times=f.point_times, ring=ring)
    mcap.write(scan, pose=pose)


def _mcap_writer(path: Path, layout: str = "generic") -> Any:
    """The LOGS helper's McapScanWriter for a simulated log (points with labels and times, poses on /pose)."""
    from ..io.logs.mcap import McapScanWriter

    return McapScanWriter(path, topic="/points", frame_id="lidar", pose_topic="/pose", world_frame="map", layout=layout)


def make_sequence(out: str | Path, frames: int = 20, sensor: str = "hdl64-512", seed: int = 0, **kwargs: Any) -> Path:
    """A small simulated SemanticKITTI sequence for tests and examples; returns ``OUT/sequences/00``.

    20 scans at hdl64-512 take a few seconds. Keyword arguments go to :func:`write_sequence` (fmt, noise, rate,
    sweep_motion, force).
    """
    summary = write_sequence(out, frames=frames, sensor=sensor, seed=seed, **kwargs)
    return Path(summary["sequence"]) if summary["sequence"] else Path(out)
