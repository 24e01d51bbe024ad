"""Poses from a log's PoseStamped, Odometry or /tf topic, interpolated to the scan times (--poses-topic)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from logs_fixtures import (
    T0,
    odometry_message,
    synthetic_scans,
    tf_message,
    trajectory,
    transform_stamped,
)

from sgmos_tools.errors import InputError
from sgmos_tools.geometry import invert
from sgmos_tools.io.logs.mcap import McapScanWriter
from sgmos_tools.io.logs.rosbag import BagScanWriter
from sgmos_tools.io.logs.source import open_log
from sgmos_tools.io.ros.messages import ODOMETRY, TF_MESSAGE, matrix_to_quaternion, quaternion_to_matrix

EXTRINSIC = np.array([[0.0, -1.0, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.8], [0.0, 0.0, 0.0, 1.0]])
N = 6


def scan_times() -> np.ndarray:
    return np.array([s.stamp for s in synthetic_scans(N, labels=False)])


def relative(P: np.ndarray) -> np.ndarray:
    return invert(P[0]) @ P


def test_quaternion_round_trip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = quaternion_to_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        q2 = matrix_to_quaternion(R)
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9


@pytest.mark.parametrize("fmt", ["mcap", "bag"])
def test_pose_stamped_interpolated_to_scan_times(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / ("log.mcap" if fmt == "mcap" else "log.bag")
    w = McapScanWriter(path) if fmt == "mcap" else BagScanWriter(path, profile="ros1")
    pose_times = T0 - 0.1 + 0.07 * np.arange(12)  # another rate and phase than the scans
    with w:
        for s in synthetic_scans(N, labels=False):
            w.write(s)
        for t, P in zip(pose_times, trajectory(pose_times), strict=True):
            w.write_pose(P, t)
    src = open_log(path, kind="mcap" if fmt == "mcap" else "ros1-bag", poses_topic="/pose")
    poses = src.dataset_poses()
    assert poses.shape == (N, 4, 4)
    np.testing.assert_allclose(poses, relative(trajectory(scan_times())), atol=1e-6)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)


def _write_tf_log(path: Path, *, static: bool = True, odometry: bool = False) -> None:
    times = T0 - 0.05 + 0.05 * np.arange(16)
    with McapScanWriter(path, frame_id="velodyne") as w:
        for s in synthetic_scans(N, labels=False):
            w.write(s)
        if static:
            w.write_message("/tf_static", TF_MESSAGE, tf_message("ros2", [transform_stamped(
                "ros2", T0, "base_link", "velodyne", EXTRINSIC)]), T0)  # fmt: skip
        for t, P in zip(times, trajectory(times), strict=True):
            if odometry:
                w.write_message("/odom", ODOMETRY, odometry_message("ros2", t, "odom", "base_link", P), t)
            else:
                other = transform_stamped("ros2", t, "odom", "wheel", np.eye(4))  # an unrelated link on /tf
                link = transform_stamped("ros2", t, "odom", "base_link", P)
                w.write_message("/tf", TF_MESSAGE, tf_message("ros2", [other, link]), t)


def test_tf_chain_with_static_extrinsic(tmp_path: Path) -> None:
    path = tmp_path / "tf.mcap"
    _write_tf_log(path)
    poses = open_log(path, kind="mcap", poses_topic="/tf").dataset_poses()
    np.testing.assert_allclose(poses, relative(trajectory(scan_times()) @ EXTRINSIC), atol=1e-6)


def test_odometry_with_static_extrinsic(tmp_path: Path) -> None:
    path = tmp_path / "odom.mcap"
    _write_tf_log(path, odometry=True)
    src = open_log(path, kind="mcap", poses_topic="/odom")
    np.testing.assert_allclose(src.dataset_poses(), relative(trajectory(scan_times()) @ EXTRINSIC), atol=1e-6)
    assert not src.warnings


def test_odometry_without_extrinsic_is_used_as_is_with_a_warning(tmp_path: Path) -> None:
    path = tmp_path / "odom.mcap"
    _write_tf_log(path, static=False, odometry=True)
    src = open_log(path, kind="mcap", poses_topic="/odom")
    np.testing.assert_allclose(src.dataset_poses(), relative(trajectory(scan_times())), atol=1e-6)
    assert any("odometry of frame 'base_link'" in w for w in src.warnings)


def test_tf_without_the_cloud_frame_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "tf.mcap"
    _write_tf_log(path, static=False)
    with pytest.raises(InputError, match="no transform for the cloud frame 'velodyne'"):
        open_log(path, kind="mcap", poses_topic="/tf").dataset_poses()


def test_scans_outside_the_pose_span_are_an_error(tmp_path: Path) -> None:
    path = tmp_path / "short.mcap"
    with McapScanWriter(path) as w:
        for s in synthetic_scans(N, labels=False):
            w.write(s)
        for t in (T0, T0 + 0.01):
            w.write_pose(np.eye(4), t - 5.0)
    with pytest.raises(InputError, match="outside the /pose poses time span"):
        open_log(path, kind="mcap", poses_topic="/pose").dataset_poses()


def test_poses_topic_must_carry_poses(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    with McapScanWriter(path) as w:
        for s in synthetic_scans(2, labels=False):
            w.write(s)
    with pytest.raises(InputError, match="expected tf2_msgs/TFMessage"):
        open_log(path, kind="mcap", poses_topic="/points")
