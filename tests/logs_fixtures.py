"""Small synthetic LiDAR scans and poses for the log tests (a spinning sensor with a few beams, in memory)."""

from __future__ import annotations

import numpy as np

from sgmos_tools.io.source import Scan

T0 = 1_700_000_000.0  # a UNIX time, so absolute per-point times are told from relative ones


def spinning_cloud(
    beams: int = 16, columns: int = 360, fov: tuple[float, float] = (-15.0, 15.0), seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 4) float32 points of a spinning LiDAR in a 20 m x 30 m room, their ring, and their sweep time (s)."""
    rng = np.random.default_rng(seed)
    el = np.radians(np.linspace(fov[0], fov[1], beams))
    az = np.linspace(-np.pi, np.pi, columns, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
    # distance to the walls of a box |x| < 10, |y| < 15, -1.7 < z < 3 around the sensor
    with np.errstate(divide="ignore"):
        t = np.min(
            np.stack(
                [
                    np.where(d[:, 0] != 0, np.abs(10.0 / d[:, 0]), np.inf),
                    np.where(d[:, 1] != 0, np.abs(15.0 / d[:, 1]), np.inf),
                    np.where(d[:, 2] > 0, 3.0 / np.maximum(d[:, 2], 1e-12), 1.7 / np.maximum(-d[:, 2], 1e-12)),
                ]
            ),
            axis=0,
        )
    xyz = d * t[:, None]
    intensity = rng.uniform(0, 1, size=(xyz.shape[0], 1))
    ring = np.repeat(np.arange(beams), columns)
    sweep = np.tile((az + np.pi) / (2 * np.pi) * 0.1, beams)
    return np.concatenate([xyz, intensity], axis=1).astype(np.float32), ring, sweep


def moving_poses(n: int, step: float = 0.5, yaw_step: float = 0.02) -> np.ndarray:
    """(n, 4, 4) poses driving forward along x while turning slowly."""
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    for i in range(n):
        c, s = np.cos(yaw_step * i), np.sin(yaw_step * i)
        poses[i, :2, :2] = [[c, -s], [s, c]]
        poses[i, :3, 3] = [step * i, 0.1 * i, 0.0]
    return poses


def synthetic_scans(n: int = 4, *, beams: int = 16, columns: int = 90, labels: bool = True) -> list[Scan]:
    """``n`` scans 0.1 s apart with per-point times and (optionally) raw SemanticKITTI labels."""
    out = []
    for i in range(n):
        pts, _ring, sweep = spinning_cloud(beams, columns, seed=i)
        lab = np.where(pts[:, 0] > 5, 252, 40).astype(np.uint32) if labels else None
        out.append(Scan(f"{i:06d}", pts, T0 + 0.1 * i, lab, sweep.astype(np.float32).astype(np.float64)))
    return out


def trajectory(t: np.ndarray, t0: float = T0) -> np.ndarray:
    """(len(t), 4, 4) poses of constant velocity and yaw rate (linear / slerp interpolation is exact on it)."""
    dt = np.asarray(t, dtype=np.float64) - t0
    out = np.repeat(np.eye(4)[None], dt.size, axis=0)
    yaw = 0.3 * dt
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw)
    out[:, :3, 3] = np.stack([5.0 * dt + 100.0, 1.0 * dt - 50.0, 0.1 * dt + 2.0], axis=1)
    return out


def transform_stamped(profile: str, stamp: float, parent: str, child: str, T: np.ndarray) -> object:
    """A rosbags geometry_msgs/TransformStamped of parent <- child."""
    from sgmos_tools.io.ros.messages import header, matrix_to_quaternion, typestore

    ts = typestore(profile)
    q = matrix_to_quaternion(T[:3, :3])
    return ts.types["geometry_msgs/msg/TransformStamped"](
        header=header(ts, stamp, parent),
        child_frame_id=child,
        transform=ts.types["geometry_msgs/msg/Transform"](
            translation=ts.types["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=ts.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def tf_message(profile: str, transforms: list[object]) -> object:
    from sgmos_tools.io.ros.messages import typestore

    return typestore(profile).types["tf2_msgs/msg/TFMessage"](transforms=transforms)


def odometry_message(profile: str, stamp: float, parent: str, child: str, T: np.ndarray) -> object:
    from sgmos_tools.io.ros.messages import header, pose_message, typestore

    ts = typestore(profile)
    cov = np.zeros(36, dtype=np.float64)
    pose = pose_message(T, stamp, parent, profile).pose
    twist = ts.types["geometry_msgs/msg/Twist"](
        linear=ts.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=ts.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    return ts.types["nav_msgs/msg/Odometry"](
        header=header(ts, stamp, parent),
        child_frame_id=child,
        pose=ts.types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=ts.types["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
    )
