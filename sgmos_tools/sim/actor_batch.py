"""All actors as one mesh, posed together: vectorised over actors (and cached over scans), since posing ~40
actors one by one in Python would cost as much as the ray casting itself."""

from __future__ import annotations

import numpy as np

from .actors import Actor
from .materials import MOVING_TWIN
from .trajectories import MOVING_MIN_DISPLACEMENT, MOVING_WINDOW, poses_from

CHUNK = 64  # scans whose actor states are computed in one go


class ActorBatch:
    """The actors' shapes concatenated once; :meth:`posed` gives the mesh, labels and hit columns at a time."""

    def __init__(self, actors: list[Actor], rate: float) -> None:
        self.actors = actors
        self.rate = rate
        self.yaw_margin = 0.0  # radians added to each actor's column span (beam azimuth offsets)
        shapes = [a.shape for a in actors]
        nv = np.array([s.vertices.shape[0] for s in shapes], dtype=np.int64)
        nt = np.array([s.n_triangles for s in shapes], dtype=np.int64)
        self.vertices = np.concatenate([s.vertices for s in shapes]) if actors else np.zeros((0, 3))
        offsets = np.concatenate([[0], np.cumsum(nv)[:-1]]) if actors else np.zeros(0, dtype=np.int64)
        self.triangles = (
            np.concatenate([s.triangles + o for s, o in zip(shapes, offsets, strict=True)])
            if actors
            else np.zeros((0, 3), dtype=np.int64)
        )
        self.vertex_actor = np.repeat(np.arange(len(actors)), nv)
        self.triangle_actor = np.repeat(np.arange(len(actors)), nt)
        self.albedo = np.concatenate([s.albedo for s in shapes]) if actors else np.zeros(0, dtype=np.float32)
        self.z = np.array([a.trajectory.z for a in actors])
        self.radius = np.array([a.radius for a in actors])
        self.height = np.array([a.shape.vertices[:, 2].max() for a in actors])
        self.static_label = np.array([(a.instance << 16) | a.semantic for a in actors], dtype=np.uint32)
        self.moving_label = np.array([(a.instance << 16) | MOVING_TWIN[a.semantic] for a in actors], dtype=np.uint32)
        self._chunk: tuple[int, np.ndarray, np.ndarray] | None = None

    def _states(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(xy (A, n, 2), heading (A, n)) of every actor at ``times``."""
        xy = np.empty((len(self.actors), times.size, 2))
        heading = np.empty((len(self.actors), times.size))
        for k, a in enumerate(self.actors):
            xy[k], heading[k] = a.trajectory.xy_heading(times)
        return xy, heading

    def states_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States at (t - h, t, t + h) for each of ``times``: (xy (A, n, 3, 2), heading (A, n, 3))."""
        h = MOVING_WINDOW / 2.0
        t3 = np.stack([times - h, times, times + h], axis=1).reshape(-1)
        xy, heading = self._states(t3)
        return xy.reshape(len(self.actors), times.size, 3, 2), heading.reshape(len(self.actors), times.size, 3)

    def states(self, t: float, scan: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """States at (t - h, t, t + h), h half the moving window; cached in chunks of scans when ``scan`` is given
        (elementwise maths: the same numbers as computing them one by one)."""
        h = MOVING_WINDOW / 2.0
        if scan is None:
            return self._states(np.asarray([t - h, t, t + h]))
        c = scan // CHUNK
        if self._chunk is None or self._chunk[0] != c:
            self._chunk = (c, *self.states_at(np.arange(c * CHUNK, (c + 1) * CHUNK) / self.rate))
        k = scan - c * CHUNK
        return self._chunk[1][:, k], self._chunk[2][:, k]

    def posed(
        self,
        t: float,
        pose: np.ndarray,
        W: int,
        sensor_pitch: np.ndarray,
        reach: float,
        scan: int | None = None,
        state: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(world vertices, raw label per triangle, albedo per triangle, (W, H) mask of the rays that may hit an
        actor) at t, seen from the sensor at ``pose``; ``sensor_pitch`` holds the H beam elevations (radians).
        ``state``: the actors' states from :meth:`states_at` when already computed."""
        xy, heading = self.states(t, scan) if state is None else state
        T = poses_from(xy[:, 1], heading[:, 1], 0.0)
        T[:, 2, 3] = self.z
        moving = np.hypot(*(xy[:, 2] - xy[:, 0]).T) > MOVING_MIN_DISPLACEMENT
        R, tr = T[:, :3, :3][self.vertex_actor], T[:, :3, 3][self.vertex_actor]
        verts = np.einsum("vij,vj->vi", R, self.vertices) + tr
        labels = np.where(moving, self.moving_label, self.static_label)[self.triangle_actor]
        # the pixels (columns x rows) each actor's bounding cylinder covers, seen from the sensor, with margins
        rel = (xy[:, 1] - pose[:2, 3]) @ pose[:2, :2]  # into the sensor's heading (its tilt is < 0.3 deg)
        d = np.hypot(rel[:, 0], rel[:, 1])
        r = self.radius + 0.3
        H = len(sensor_pitch)
        mask = np.zeros((W, H), dtype=bool)
        if np.any(d <= r + 0.5):
            mask[:] = True
        else:
            for k in np.nonzero(d <= reach)[0]:
                yaw = np.arctan2(rel[k, 1], rel[k, 0])
                half = np.arcsin(min(1.0, r[k] / d[k])) + 0.02 + self.yaw_margin
                c0 = int(np.floor(0.5 * (1.0 - (yaw + half) / np.pi) * W)) - 1
                c1 = int(np.ceil(0.5 * (1.0 - (yaw - half) / np.pi) * W)) + 1
                near, far = d[k] - r[k], d[k] + r[k]
                dz_top, dz_bottom = self.z[k] + self.height[k] - pose[2, 3], self.z[k] - pose[2, 3]
                top = np.arctan2(dz_top, near if dz_top > 0 else far) + 0.02
                bottom = np.arctan2(dz_bottom, far if dz_bottom > 0 else near) - 0.02
                rows = (sensor_pitch <= top) & (sensor_pitch >= bottom)
                mask[np.arange(c0, c1 + 1) % W] |= rows
        return verts, labels, self.albedo, mask
