"""TUM trajectories (``poses.tum``): the format evo reads, checked against a quaternion -> matrix formula written
here (axis-angle / Rodrigues), and written by preprocess with the store's scan times."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sgmos_tools.io.tum import format_tum, write_tum
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.store import open_store


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def quat_to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, float]:
    """(axis, angle) of an (x, y, z, w) unit quaternion."""
    v, w = q[:3], q[3]
    s = np.linalg.norm(v)
    return (v / s if s > 0 else np.array([1.0, 0, 0])), 2 * np.arctan2(s, w)


def random_poses(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        angle = np.pi if i == 1 else rng.uniform(0, np.pi)  # scan 1: a half turn (trace -1, the hard case)
        poses[i, :3, :3] = rodrigues(rng.normal(size=3), angle)
        poses[i, :3, 3] = rng.uniform(-500, 500, 3)
    times = 1.7e9 + np.cumsum(rng.uniform(0.09, 0.11, n))  # UNIX times: 17 digits must survive
    return times, poses


def test_tum_lines_hold_time_translation_and_quaternion(tmp_path: Path) -> None:
    times, poses = random_poses(12, seed=4)
    write_tum(tmp_path / "p.tum", times, poses)
    rows = np.loadtxt(tmp_path / "p.tum")  # what evo's file reader does: whitespace columns, one pose a line
    assert rows.shape == (12, 8)
    np.testing.assert_array_equal(rows[:, 0], times)
    np.testing.assert_array_equal(rows[:, 1:4], poses[:, :3, 3])
    for row, P in zip(rows, poses, strict=True):
        q = row[4:]
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15) and q[3] >= 0
        axis, angle = quat_to_axis_angle(q)
        np.testing.assert_allclose(rodrigues(axis, angle), P[:3, :3], atol=1e-12)


def test_tum_rejects_mismatched_lengths() -> None:
    times, poses = random_poses(3, seed=1)
    with pytest.raises(ValueError, match="3 times"):
        format_tum(times, poses[:2])


def test_preprocess_writes_poses_tum_with_the_scan_times(kitti_seq: Path, tmp_path: Path) -> None:
    preprocess_input(kitti_seq, tmp_path / "s", sensor="hdl64-512", poses="dataset", frames="0:3")
    store = open_store(tmp_path / "s")
    rows = np.loadtxt(store.root / "poses.tum", ndmin=2)
    kitti_times = np.loadtxt(kitti_seq / "times.txt")[:3]
    np.testing.assert_array_equal(rows[:, 0], kitti_times)
    np.testing.assert_array_equal(rows[:, 1:4], store.poses[:, :3, 3])
    for row, P in zip(rows, store.poses, strict=True):
        axis, angle = quat_to_axis_angle(row[4:])
        # KITTI's poses.txt rotations are orthonormal only to ~1e-7 (printed with 9 digits): a quaternion holds the
        # nearest rotation, so the band is the matrix's own departure from a rotation
        off = np.abs(P[:3, :3] @ P[:3, :3].T - np.eye(3)).max()
        assert off < 1e-5
        np.testing.assert_allclose(rodrigues(axis, angle), P[:3, :3], atol=4 * off + 1e-12)
