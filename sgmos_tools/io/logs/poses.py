"""LiDAR poses from a log's pose topic (geometry_msgs/PoseStamped, nav_msgs/Odometry or tf2_msgs/TFMessage).

- PoseStamped: taken as the LiDAR pose (world <- sensor), as :class:`~sgmos_tools.io.logs.mcap.McapScanWriter`
  writes it.
- Odometry: the pose of ``child_frame_id``; when /tf_static links that frame to the cloud's frame, the extrinsic
  is applied, otherwise the odometry is used as the LiDAR pose (and a warning says so).
- TFMessage (/tf, plus /tf_static when the log has it): the chain from the cloud's ``header.frame_id`` up to the
  root of its tree, every dynamic link interpolated.

Poses are interpolated to the scan times (linear translation, spherical-linear rotation); scans more than
``MAX_EXTRAPOLATION_S`` outside the pose topic's time span are an error. The result is made relative to the first
scan (first pose = identity), like KITTI's poses and KISS-ICP's.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from ...errors import InputError
from ...geometry import invert
from ..ros.messages import ODOMETRY, POSE_STAMPED, TF_MESSAGE, matrix_to_quaternion, normalize_type, poses_from_message
from ..ros.messages import quaternion_to_matrix as _q2m

MAX_EXTRAPOLATION_S = 0.5
TF_STATIC = "/tf_static"


def _slerp(q0: np.ndarray, q1: np.ndarray, a: np.ndarray) -> np.ndarray:
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot).clip(-1.0, 1.0)
    theta = np.arccos(dot)
    small = theta < 1e-6
    s = np.where(small, 1.0, np.sin(theta))
    w0 = np.where(small, 1.0 - a, np.sin((1.0 - a) * theta) / s)
    w1 = np.where(small, a, np.sin(a * theta) / s)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def interpolate_poses(times: np.ndarray, poses: np.ndarray, at: np.ndarray, *, what: str = "poses") -> np.ndarray:
    """(M, 4, 4) poses at times ``at`` from a time series (times need not be sorted; duplicates are fine)."""
    order = np.argsort(times, kind="stable")
    t, P = np.asarray(times, dtype=np.float64)[order], np.asarray(poses, dtype=np.float64)[order]
    at = np.asarray(at, dtype=np.float64)
    outside = (at < t[0] - MAX_EXTRAPOLATION_S) | (at > t[-1] + MAX_EXTRAPOLATION_S)
    if outside.any():
        raise InputError(
            None,
            f"{int(outside.sum())} of {at.size} scans lie outside the {what} time span "
            f"[{t[0]:.3f}, {t[-1]:.3f}] s (scan times {at.min():.3f} to {at.max():.3f} s)",
        )
    if t.size == 1:
        return np.repeat(P[:1], at.size, axis=0)
    j = np.searchsorted(t, at, side="right").clip(1, t.size - 1)
    i = j - 1
    span = t[j] - t[i]
    a = np.divide(at - t[i], span, out=np.zeros_like(at), where=span > 0).clip(0.0, 1.0)
    quats = np.array([matrix_to_quaternion(R) for R in P[:, :3, :3]])
    q = _slerp(quats[i], quats[j], a)
    out = np.repeat(np.eye(4)[None], at.size, axis=0)
    out[:, :3, :3] = np.array([_q2m(x) for x in q])
    out[:, :3, 3] = P[i, :3, 3] * (1 - a[:, None]) + P[j, :3, 3] * a[:, None]
    return out


def _read(source: Any, topics: set[str]) -> dict[str, list[tuple[float, str, str, np.ndarray]]]:
    out: dict[str, list[tuple[float, str, str, np.ndarray]]] = defaultdict(list)
    for i, (topic, typ, _log, data, handle) in enumerate(source.backend.messages(topics)):
        out[topic].extend(poses_from_message(source.decode(data, handle, topic, i), typ))
    return out


def _tf_chain(
    dynamic: list[tuple[float, str, str, np.ndarray]],
    static: list[tuple[float, str, str, np.ndarray]],
    frame: str,
    at: np.ndarray,
) -> np.ndarray:
    """root <- ``frame`` at times ``at`` through the tf tree (dynamic links interpolated)."""
    dyn: dict[str, tuple[str, list[float], list[np.ndarray]]] = {}
    for t, parent, child, T in dynamic:
        entry = dyn.setdefault(child, (parent, [], []))
        entry[1].append(t)
        entry[2].append(T)
    stat = {child: (parent, T) for _t, parent, child, T in static}
    out = np.repeat(np.eye(4)[None], at.size, axis=0)
    f, seen = frame, {frame}
    while f in dyn or f in stat:
        if f in dyn:
            parent, ts, Ts = dyn[f]
            link = interpolate_poses(np.asarray(ts), np.asarray(Ts), at, what=f"tf {parent} <- {f}")
        else:
            parent, T = stat[f]
            link = np.repeat(T[None], at.size, axis=0)
        out = link @ out
        if parent in seen:
            raise InputError(None, f"tf has a loop through frame {parent!r}")
        seen.add(parent)
        f = parent
    if f == frame:
        frames = sorted({c for _t, _p, c, _T in dynamic} | set(stat))
        raise InputError(None, f"tf has no transform for the cloud frame {frame!r} (child frames: {frames})")
    return out


def _static_link(static: list[tuple[float, str, str, np.ndarray]], frame: str, ancestor: str) -> np.ndarray | None:
    """``ancestor`` <- ``frame`` through static links only, or None when ``ancestor`` is not above ``frame``."""
    parents = {child: (parent, T) for _t, parent, child, T in static}
    out, f = np.eye(4), frame
    for _ in range(len(parents) + 1):
        if f == ancestor:
            return out
        if f not in parents:
            return None
        parent, T = parents[f]
        out, f = T @ out, parent
    return None


def poses_at(source: Any, topic: str, stamps: np.ndarray, *, cloud_frame: str) -> np.ndarray:
    """LiDAR poses at ``stamps`` from ``topic`` of ``source`` (a LogSource); see the module docstring."""
    typ = normalize_type(source.table[topic][0])
    has_static = TF_STATIC in source.table and topic != TF_STATIC
    series = _read(source, {topic, TF_STATIC} if has_static else {topic})
    dyn, static = series.get(topic, []), series.get(TF_STATIC, [])
    if not dyn:
        raise InputError(source.path, f"poses topic {topic} holds no messages")
    try:
        if typ == TF_MESSAGE:
            poses = _tf_chain(dyn, static, cloud_frame, stamps)
        else:
            poses = interpolate_poses(
                np.array([d[0] for d in dyn]), np.array([d[3] for d in dyn]), stamps, what=f"{topic} poses"
            )
            child = dyn[0][2]
            if typ == ODOMETRY and child and child != cloud_frame:
                ext = _static_link(static, cloud_frame, child)
                if ext is not None:
                    poses = poses @ ext
                else:
                    source._warn(
                        f"{topic}: odometry of frame {child!r} used as the pose of the cloud frame {cloud_frame!r} "
                        "(no /tf_static link between them)"
                    )
            elif typ not in (ODOMETRY, POSE_STAMPED):
                raise InputError(source.path, f"{topic} ({typ}) carries no poses")
    except InputError as e:
        raise InputError(source.path, e.problem) from None
    return invert(poses[0]) @ poses
