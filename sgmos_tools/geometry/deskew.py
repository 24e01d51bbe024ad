"""Deskewing: move every point of a spinning-LiDAR scan into the sensor frame of one reference instant.

A spinning sensor reports each point in the sensor frame of its own firing time t. With the ego's motion over
the scan modelled as a constant twist xi (per second, in the sensor frame: translation rho, rotation omega),
the sensor frame at t is ``exp((t - t_ref) xi)`` in the frame at t_ref, so ``p_ref = exp((t - t_ref) xi) p_t``.
The twist comes from the sequence's poses (dataset, log or a pose file): :func:`twist_between` of the previous
and the current scan pose, the constant-velocity model KISS-ICP uses for its own deskewing.

Times are seconds (float64) relative to any fixed instant of the scan (its stamp or its start; ``reference``
is on the same clock); ``None`` means the source gave no usable times and the points are returned unchanged.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

_EPS = 1e-10


def _hat(w: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew-symmetric matrices."""
    z = np.zeros(w.shape[:-1])
    return np.stack(
        [
            np.stack([z, -w[..., 2], w[..., 1]], -1),
            np.stack([w[..., 2], z, -w[..., 0]], -1),
            np.stack([-w[..., 1], w[..., 0], z], -1),
        ],
        -2,
    )


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """(..., 6) twists (rho, omega) -> (..., 4, 4) rigid transforms (closed form, Rodrigues and the V matrix)."""
    xi = np.asarray(xi, dtype=np.float64)
    rho, w = xi[..., :3], xi[..., 3:]
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = _hat(w)
    K2 = K @ K
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    c = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    eye = np.broadcast_to(np.eye(3), K.shape)
    R = eye + a * K + b * K2
    V = eye + b * K + c * K2
    T = np.zeros((*xi.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = (V @ rho[..., None])[..., 0]
    T[..., 3, 3] = 1.0
    return T


def se3_log(T: np.ndarray) -> np.ndarray:
    """A (4, 4) rigid transform -> its twist (rho, omega), the inverse of :func:`se3_exp` (rotation < pi)."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    cos = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(cos))
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    w = 0.5 * vee * (1.0 + th**2 / 6.0) if th < 1e-6 else th / (2.0 * np.sin(th)) * vee
    K = _hat(w)
    if th < 1e-6:
        Vinv = np.eye(3) - 0.5 * K + K @ K / 12.0
    else:
        Vinv = np.eye(3) - 0.5 * K + (1.0 - th * np.sin(th) / (2.0 * (1.0 - np.cos(th)))) / th**2 * (K @ K)
    return np.concatenate([Vinv @ t, w])


def twist_between(T_a: np.ndarray, T_b: np.ndarray, dt: float) -> np.ndarray:
    """Per-second twist (in frame a) that carries pose ``T_a`` to ``T_b`` in ``dt`` seconds of constant motion."""
    if not (np.isfinite(dt) and dt > _EPS):
        raise InputError(None, f"cannot derive a velocity over {dt} s between two poses")
    return se3_log(np.linalg.solve(np.asarray(T_a, dtype=np.float64), np.asarray(T_b, dtype=np.float64))) / dt


def deskew(points: np.ndarray, times: np.ndarray | None, twist: np.ndarray, *, reference: float = 0.0) -> np.ndarray:
    """A copy of (N, >=3) ``points`` with x, y, z moved into the sensor frame at ``reference`` (seconds).

    ``times`` (N,) float64 per-point seconds on the clock of ``reference``; None: returned unchanged (copy).
    Points whose time is not finite are left where they are. Other columns (intensity) are kept.
    """
    pts = np.array(points, copy=True)
    if times is None:
        return pts
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.shape[0] != pts.shape[0]:
        raise InputError(None, f"{t.shape[0]} point times for {pts.shape[0]} points")
    dt = np.where(np.isfinite(t), t - reference, 0.0)
    xi = np.asarray(twist, dtype=np.float64).reshape(6)
    T = se3_exp(dt[:, None] * xi[None, :])
    xyz = pts[:, :3].astype(np.float64)
    moved = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    pts[:, :3] = moved.astype(pts.dtype)
    return pts
