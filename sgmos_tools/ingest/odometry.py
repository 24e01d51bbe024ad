"""LiDAR odometry with KISS-ICP through its Python API, plus drift figures against reference poses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, InputError
from ..native.guards import native_array, positive
from ..sensors.model import Sensor
from .point_times import deskew_fractions, sanitize_point_times

# Raw KITTI scans carry a vertical-angle bias of about 0.205 degrees (kiss-icp's KITTI reader corrects it).
KITTI_VERTICAL_CORRECTION_DEG = 0.205


def correct_kitti_scan(xyz: np.ndarray, degrees: float = KITTI_VERTICAL_CORRECTION_DEG) -> np.ndarray:
    """Rotate each point about the axis z x p by ``degrees`` (the KITTI intrinsic-calibration fix), float64.

    Used for odometry only; the stored points are never altered.
    """
    p = np.asarray(xyz, dtype=np.float64)
    axis = np.cross(p, np.array([0.0, 0.0, 1.0]))
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    axis = np.divide(axis, norm, out=np.zeros_like(axis), where=norm > 0)
    theta = np.radians(degrees)
    # Rodrigues' rotation of p about the unit axis
    cos, sin = np.cos(theta), np.sin(theta)
    cross = np.cross(axis, p)
    dot = np.sum(axis * p, axis=1, keepdims=True)
    return p * cos + cross * sin + axis * dot * (1.0 - cos)


class KissOdometry:
    """Registers scans one by one with KISS-ICP and returns the LiDAR-frame pose of each (first = identity)."""

    def __init__(
        self,
        sensor: Sensor,
        *,
        voxel_size: float | None = None,
        deskew: bool = True,
        kitti_correction: bool = False,
        min_range: float | None = None,
        max_range: float | None = None,
    ) -> None:
        from kiss_icp.config import KISSConfig
        from kiss_icp.kiss_icp import KissICP

        cfg = KISSConfig()
        cfg.data.max_range = float(max_range if max_range is not None else min(sensor.max_range, 100.0))
        cfg.data.min_range = float(min_range if min_range is not None else max(sensor.min_range, 2.0))
        cfg.data.deskew = deskew
        # KISSConfig() leaves voxel_size None (kiss-icp's own loader fills it in); the Python API needs it set.
        cfg.mapping.voxel_size = float(voxel_size if voxel_size is not None else cfg.data.max_range / 100.0)
        positive(cfg.mapping.voxel_size, "KISS-ICP voxel size")
        if not 0.0 <= cfg.data.min_range < cfg.data.max_range:
            raise ConfigError(
                f"KISS-ICP needs 0 <= min_range < max_range, got {cfg.data.min_range}, {cfg.data.max_range}"
            )
        self.config = cfg
        self.kitti_correction = kitti_correction
        self._icp = KissICP(cfg)
        self.poses: list[np.ndarray] = []

    def register(self, points: np.ndarray, point_times: np.ndarray | None = None) -> np.ndarray:
        """Register one scan; ``point_times`` (seconds, any offset) enable deskewing. Returns its 4x4 pose.

        The times go through :func:`sanitize_point_times` (unusable ones: no deskewing, an empty time array, so
        KISS-ICP never divides by a zero span); a scan with no finite point is not handed to KISS-ICP at all:
        its pose carries the previous motion on (constant velocity).
        """
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] < 3:
            raise InputError(None, f"points must have shape (N, 3+), got {pts.shape}")
        xyz = pts[:, :3].astype(np.float64)
        keep = np.isfinite(xyz).all(axis=1)
        if point_times is not None and np.size(point_times) != keep.shape[0]:
            # kiss-icp's C++ fails on a length mismatch: refuse it here
            raise InputError(None, f"{np.size(point_times)} point times for {keep.shape[0]} points")
        times, _problem = sanitize_point_times(point_times, keep.shape[0])
        xyz = xyz[keep]
        if xyz.shape[0] == 0:
            return self._carry_over()
        if self.kitti_correction:
            xyz = correct_kitti_scan(xyz)
        t = deskew_fractions(None if times is None else times[keep])
        # the C++ side aborts on NaN (Sophus) and on a times/points length mismatch: check both here
        xyz = native_array(xyz, "KISS-ICP points", dtype=np.float64, shape=(None, 3), finite=True)
        t = native_array(t, "KISS-ICP point times", dtype=np.float64, shape=(None,), finite=True)
        if t.size not in (0, xyz.shape[0]) or (t.size and not (t.min() >= 0.0 and t.max() <= 1.0)):
            raise InputError(None, f"KISS-ICP point times: {t.size} values in [0, 1] for {xyz.shape[0]} points needed")
        self._icp.register_frame(xyz, t)
        pose = np.asarray(self._icp.last_pose, dtype=np.float64).copy()
        self.poses.append(pose)
        return pose

    def _carry_over(self) -> np.ndarray:
        """The pose of an empty scan: the last pose moved on by the last motion (KISS-ICP's own prediction)."""
        pose = np.asarray(self._icp.last_pose @ self._icp.last_delta, dtype=np.float64)
        self._icp.last_pose = pose
        self.poses.append(pose.copy())
        return pose.copy()


@dataclass(frozen=True)
class Drift:
    """Translation error of estimated against reference poses, after aligning the first poses."""

    mean_m: float
    max_m: float
    final_m: float
    per_frame_m: float
    path_length_m: float

    @property
    def final_percent(self) -> float:
        return 100.0 * self.final_m / self.path_length_m if self.path_length_m > 0 else 0.0

    def as_dict(self) -> dict[str, float]:
        return {
            "mean_m": self.mean_m,
            "max_m": self.max_m,
            "final_m": self.final_m,
            "per_frame_m": self.per_frame_m,
            "path_length_m": self.path_length_m,
            "final_percent": self.final_percent,
        }


def drift(estimated: np.ndarray, reference: np.ndarray) -> Drift:
    """Position error per frame of ``estimated`` against ``reference`` (both (N, 4, 4)), first frames aligned."""
    from ..geometry import invert

    est = invert(estimated[0]) @ np.asarray(estimated)
    ref = invert(reference[0]) @ np.asarray(reference)
    err = np.linalg.norm(est[:, :3, 3] - ref[:, :3, 3], axis=1)
    steps = np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1)
    n = max(len(err) - 1, 1)
    return Drift(float(err.mean()), float(err.max()), float(err[-1]), float(err[-1] / n), float(steps.sum()))
