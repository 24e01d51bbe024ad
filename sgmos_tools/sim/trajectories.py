"""Paths (straight lines joined by circular turns) and speed profiles: where every vehicle and walker is, when.

A :class:`Trajectory` is a :class:`Path` (position and heading by arc length) and a :class:`SpeedProfile`
(arc length by time, tabulated on a fine grid). All evaluation is vectorised and exact for a given time, so the
simulator can ask for any pose at any time (e.g. per azimuth slice of a sweep).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..native.jit import numba

# The moving rule: an actor counts as moving in a scan when it travels more than MOVING_MIN_DISPLACEMENT metres
# during the scan period centred on the scan time (i.e. faster than 0.1 m/s on average over that sweep).
MOVING_WINDOW = 0.1
MOVING_MIN_DISPLACEMENT = 0.01


def _right_normal(u: np.ndarray) -> np.ndarray:
    return np.array([u[1], -u[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def offset_polyline(points: np.ndarray, d: float, closed: bool) -> np.ndarray:
    """The polyline shifted ``d`` metres to the right of its direction of travel (mitred corners)."""
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    out = np.empty_like(p)
    for i in range(n):
        has_in = closed or i > 0
        has_out = closed or i < n - 1
        n_in = _right_normal(_unit(p[i] - p[i - 1])) if has_in else None
        n_out = _right_normal(_unit(p[(i + 1) % n] - p[i])) if has_out else None
        if n_in is None:
            if n_out is None:  # an open polyline of one point has no direction to offset along
                raise ValueError("an open polyline needs at least two points to be offset")
            out[i] = p[i] + d * n_out
        elif n_out is None:
            out[i] = p[i] + d * n_in
        else:
            out[i] = p[i] + d * (n_in + n_out) / (1.0 + float(n_in @ n_out))
    return out


class Path:
    """A planar path through waypoints, corners rounded with circular arcs; evaluated by arc length.

    Closed paths start at their first waypoint, which must lie on a straight stretch (no turn there).
    """

    def __init__(self, waypoints: np.ndarray, radius: float | np.ndarray = 8.0, *, closed: bool = False) -> None:
        p = np.asarray(waypoints, dtype=np.float64)
        n = len(p)
        radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
        self.closed = closed
        # per vertex: tangent-in point a, tangent-out point b, arc (centre, radius, start angle, sign, angle)
        a_pts: list[np.ndarray] = []
        b_pts: list[np.ndarray] = []
        arcs: list[tuple[np.ndarray, float, float, float, float] | None] = []
        for i in range(n):
            if not closed and (i == 0 or i == n - 1):
                a_pts.append(p[i])
                b_pts.append(p[i])
                arcs.append(None)
                continue
            u1, u2 = _unit(p[i] - p[i - 1]), _unit(p[(i + 1) % n] - p[i])
            cross = u1[0] * u2[1] - u1[1] * u2[0]
            theta = math.atan2(cross, float(u1 @ u2))
            if abs(theta) < 1e-9:
                a_pts.append(p[i])
                b_pts.append(p[i])
                arcs.append(None)
                continue
            if closed and i == 0:
                raise ValueError("a closed path must start on a straight stretch")
            r = float(radii[i])
            tl = r * math.tan(abs(theta) / 2.0)
            a, b = p[i] - u1 * tl, p[i] + u2 * tl
            sign = 1.0 if theta > 0 else -1.0
            centre = a - sign * _right_normal(u1) * r
            phi0 = math.atan2(a[1] - centre[1], a[0] - centre[0])
            a_pts.append(a)
            b_pts.append(b)
            arcs.append((centre, r, phi0, sign, abs(theta)))
        segs = []  # (kind, length, x0, y0, ux|cx, uy|cy, r, phi0, sign)
        last = n if closed else n - 1
        for i in range(last):
            j = (i + 1) % n
            start, end = b_pts[i], a_pts[j]
            length = float(np.linalg.norm(end - start))
            if length > 1e-12:
                u = (end - start) / length
                segs.append((0, length, start[0], start[1], u[0], u[1], 0.0, 0.0, 0.0))
            arc = arcs[j]
            if arc is not None and (closed or j < n - 1):
                c, r, phi0, sign, ang = arc
                segs.append((1, r * ang, 0.0, 0.0, c[0], c[1], r, phi0, sign))
        seg = np.asarray(segs, dtype=np.float64)
        self._kind = seg[:, 0]
        self._len = seg[:, 1]
        self._start = np.concatenate([[0.0], np.cumsum(self._len)[:-1]])
        self._seg = seg
        self.length = float(self._len.sum())

    def _wrap(self, s: np.ndarray) -> np.ndarray:
        return np.mod(s, self.length) if self.closed else np.clip(s, 0.0, self.length)

    def evaluate(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(xy (..., 2), heading (...)) at arc length ``s`` (wrapped on closed paths, clamped on open ones)."""
        s = self._wrap(np.asarray(s, dtype=np.float64))
        idx = np.clip(np.searchsorted(self._start, s, side="right") - 1, 0, len(self._len) - 1)
        d = s - self._start[idx]
        g = self._seg[idx]
        is_arc = g[..., 0] == 1
        # lines
        lx, ly = g[..., 2] + g[..., 4] * d, g[..., 3] + g[..., 5] * d
        lh = np.arctan2(g[..., 5], g[..., 4])
        # arcs
        r = np.where(is_arc, g[..., 6], 1.0)
        phi = g[..., 7] + g[..., 8] * d / r
        ax, ay = g[..., 4] + r * np.cos(phi), g[..., 5] + r * np.sin(phi)
        ah = phi + g[..., 8] * (math.pi / 2.0)
        xy = np.stack([np.where(is_arc, ax, lx), np.where(is_arc, ay, ly)], axis=-1)
        return xy, np.where(is_arc, ah, lh)

    def locate(self, xy: np.ndarray, step: float = 0.25) -> float:
        """Arc length of the path point nearest to ``xy`` (sampled every ``step`` metres)."""
        s = np.arange(0.0, self.length, step)
        pts, _ = self.evaluate(s)
        return float(s[np.argmin(np.sum((pts - np.asarray(xy)) ** 2, axis=1))])

    def turn_centres(self) -> np.ndarray:
        """Arc length at the middle of every turn (for slowing down before corners)."""
        arcs = self._kind == 1
        return self._start[arcs] + self._len[arcs] / 2.0


def lane(centre: np.ndarray, offset: float, radius: float, *, closed: bool) -> Path:
    """A lane ``offset`` metres right of a centre polyline; turns keep concentric radii."""
    pts = offset_polyline(centre, offset, closed)
    n = len(pts)
    radii = np.full(n, radius)
    for i in range(n):
        if not closed and (i == 0 or i == n - 1):
            continue
        u1, u2 = centre[i] - centre[i - 1], centre[(i + 1) % n] - centre[i]
        cross = u1[0] * u2[1] - u1[1] * u2[0]
        radii[i] = max(radius + (offset if cross > 0 else -offset), 1.0)
    return Path(pts, radii, closed=closed)


@dataclass
class SpeedProfile:
    """Arc length s(t) tabulated every ``dt`` seconds from t = 0; constant speed beyond the table."""

    s: np.ndarray
    dt: float

    def at(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        grid_end = (len(self.s) - 1) * self.dt
        v_end = (self.s[-1] - self.s[-2]) / self.dt
        inside = np.interp(t, np.arange(len(self.s)) * self.dt, self.s)
        return np.where(t > grid_end, self.s[-1] + (t - grid_end) * v_end, inside)

    def speed(self, t: np.ndarray | float, h: float = 0.01) -> np.ndarray:
        return (self.at(np.asarray(t) + h) - self.at(np.asarray(t) - h)) / (2 * h)

    @property
    def duration(self) -> float:
        return (len(self.s) - 1) * self.dt


def keyframe_profile(times: list[float], speeds: list[float], s0: float, duration: float, dt: float = 0.01):
    """Speed piecewise linear through (time, speed) keyframes (held after the last one), integrated exactly."""
    t = np.arange(0.0, duration + 2 * dt, dt)
    v = np.interp(t, times, speeds)
    s = s0 + np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) * 0.5 * dt)])
    return SpeedProfile(s, dt)


def drive_profile(
    path: Path,
    *,
    s0: float,
    v0: float,
    cruise: float,
    duration: float,
    corner_speed: float = 4.5,
    stops: tuple[tuple[float, float], ...] = (),
    leader: SpeedProfile | None = None,
    spacing: float = 7.5,
    dt: float = 0.02,
) -> SpeedProfile:
    """A driver: cruise speed, slow through turns, halt at stop lines (arc length, seconds), keep distance to a
    leader on the same path. Integrated with limited acceleration (1.5 m/s^2) and braking (4 m/s^2)."""
    n = math.ceil(duration / dt) + 2
    lead = leader.at(np.arange(n) * dt) if leader is not None else np.zeros(0)
    stop_s = np.array([st[0] for st in stops], dtype=np.float64)
    stop_dwell = np.array([st[1] for st in stops], dtype=np.float64)
    out = _drive(n, dt, s0, v0, cruise, corner_speed, path.turn_centres(), path.length, path.closed,
                 stop_s, stop_dwell, lead, spacing)  # fmt: skip
    return SpeedProfile(out, dt)


@numba.njit(cache=True)
def _drive(n, dt, s0, v0, cruise, corner_speed, corners, L, closed, stop_s, stop_dwell, lead, spacing):
    """The integration loop of :func:`drive_profile` (compiled: scenes build in a fraction of a second)."""
    out = np.empty(n)
    s, v = s0, v0
    hold_until = -1.0
    done_lap = np.full(stop_s.size, -(2**62), dtype=np.int64)  # the last lap each stop line was served
    for k in range(n):
        t = k * dt
        out[k] = s
        vt = cruise
        for c in corners:
            d = ((c - s + L / 2.0) % L - L / 2.0) if closed else c - s
            if -6.0 <= d <= 6.0:
                vt = min(vt, corner_speed)
            elif d > 6.0:
                vt = min(vt, math.sqrt(corner_speed**2 + 2.0 * 1.5 * (d - 6.0)))
        if t < hold_until:
            vt = 0.0
        else:
            for j in range(stop_s.size):
                ss = stop_s[j]
                d = ((ss - s + L / 2.0) % L - L / 2.0) if closed else ss - s
                lap = np.int64(np.round((s - ss) / L)) if closed else np.int64(0)
                if done_lap[j] == lap or d < -1.0 or d > 60.0:
                    continue
                vt = min(vt, math.sqrt(2.0 * 2.0 * max(d - 0.6, 0.0)))
                if d < 1.2 and (v < 0.5 or d < 0.3):
                    hold_until = t + stop_dwell[j]
                    done_lap[j] = lap
                    vt = 0.0
        if lead.size:
            gap = lead[k] - s - spacing
            vt = min(vt, max(gap, 0.0) / 1.2)
        a = min(max((vt - v) / 0.5, -4.0), 1.5)
        v = max(v + a * dt, 0.0)
        s += v * dt
    return out


@dataclass
class Trajectory:
    """Where an object is at any time: its path, its speed profile and the height of its ground."""

    path: Path
    profile: SpeedProfile
    z: float = 0.0

    def xy_heading(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        return self.path.evaluate(self.profile.at(t))

    def pose(self, t: float) -> np.ndarray:
        """4x4 world <- object (x forward along the path, z up)."""
        return poses_from(*self.xy_heading(np.asarray([t])), self.z)[0]

    def displacement(self, t0: float, t1: float) -> float:
        xy, _ = self.xy_heading(np.asarray([t0, t1]))
        return float(np.linalg.norm(xy[1] - xy[0]))

    def moving(self, t: float) -> bool:
        """The moving rule (see module docstring): travels over 1 cm within the scan period around ``t``."""
        h = MOVING_WINDOW / 2.0
        return self.displacement(t - h, t + h) > MOVING_MIN_DISPLACEMENT


def poses_from(xy: np.ndarray, heading: np.ndarray, z: float, pitch=0.0, roll=0.0) -> np.ndarray:
    """(N, 4, 4) poses from planar positions, headings and optional pitch/roll (radians)."""
    xy, heading = np.atleast_2d(xy), np.atleast_1d(heading)
    n = heading.shape[0]
    cy, sy = np.cos(heading), np.sin(heading)
    cp, sp = np.cos(pitch) * np.ones(n), np.sin(pitch) * np.ones(n)
    cr, sr = np.cos(roll) * np.ones(n), np.sin(roll) * np.ones(n)
    T = np.zeros((n, 4, 4))
    # R = Rz(yaw) @ Ry(pitch) @ Rx(roll)
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    T[:, 2, 0], T[:, 2, 1], T[:, 2, 2] = -sp, cp * sr, cp * cr
    T[:, 0, 3], T[:, 1, 3], T[:, 2, 3] = xy[:, 0], xy[:, 1], z
    T[:, 3, 3] = 1.0
    return T
