"""The simulated spinning LiDAR: Open3D ray casting of the scene at the sensor's beam pattern, with noise.

Firing 'sensor' (the default for a sensor with a beam table): column m fires at yaw pi (1 - 2 m / W), each beam
at its table elevation and its azimuth offset, from its beam origin (Ouster), at its own time (rolling shutter
by default: each column cast from the pose at its firing instant, actors moving within the sweep). Firing 'grid'
(the default for the uniform presets, which publish no table; kept for exactness tests): one ray through the
centre of every range-image pixel of the project's spherical projection, so `project()` fills the image by
construction. Points come in firing order (column by column, each column top beam first) in the sensor frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, InputError
from ..geometry import invert
from ..native.guards import native_array
from ..sensors.model import Sensor
from ..sensors.presets import get_sensor
from .actor_batch import ActorBatch
from .kernels import make_rays, make_rays_sweep, sensor_model
from .meshes import Mesh
from .scene import Scene

CAST_CHUNK = 16384  # rays per Open3D call


@dataclass(frozen=True)
class Noise:
    """Range noise (nearly Gaussian, metres, clipped at 3 sigma), random dropouts, intensity noise.

    Dropouts are more likely for dark or grazing returns (intensity below ``dark``) and far returns.
    """

    range_std: float = 0.012
    dropout: float = 0.004
    dark_dropout: float = 0.35
    dark: float = 0.02
    far_dropout: float = 0.08
    intensity_std: float = 0.01

    @classmethod
    def off(cls) -> Noise:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class Frame:
    """One simulated scan with everything known about it.

    points (N, 4) float32 x, y, z, intensity in the sensor frame; labels (N,) uint32 SemanticKITTI raw labels
    (instance << 16 | semantic); pose (4, 4) map <- LiDAR, the map frame being the LiDAR frame of scan 0;
    world_pose the same in the scene's frame; stamp in seconds; point_times (N,) seconds relative to the stamp
    (only with sweep motion); ray (N,) index of each point's ray (column * H + row); hit_range (N,) the exact
    distance to the surface hit (before range noise).
    """

    points: np.ndarray
    labels: np.ndarray
    pose: np.ndarray
    world_pose: np.ndarray
    stamp: float
    point_times: np.ndarray | None
    ray: np.ndarray
    hit_range: np.ndarray


FIRINGS = ("auto", "sensor", "grid")


def fired_rays(sensor: Sensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """From the beam table, in firing order (column-major, rows top-down): (W * H, 3) unit directions,
    (W * H, 3) beam origins, (W * H,) the firing column's fraction of the sweep and each beam's time offset (s)."""
    t = sensor.beams
    if t is None:
        raise ValueError(f"sensor {sensor.name!r} has no beam table to fire")
    H, W = sensor.H, sensor.W
    psi = np.pi * (1.0 - 2.0 * np.arange(W) / W)  # firing yaw of column m: beams.py's column convention
    el = np.radians(np.asarray(t.elevation))
    az = np.radians(np.asarray(t.azimuth or (0.0,) * H))
    yaw = psi[:, None] + az[None, :]
    ce = np.cos(el)[None, :]
    d = np.stack([np.cos(yaw) * ce, np.sin(yaw) * ce, np.broadcast_to(np.sin(el), (W, H))], axis=-1)
    n = t.beam_origin_m
    o = np.stack([np.broadcast_to(n * np.cos(psi)[:, None], (W, H)), np.broadcast_to(n * np.sin(psi)[:, None], (W, H)),
                  np.full((W, H), t.lidar_z_m)], axis=-1)  # fmt: skip
    offs = np.asarray(t.time_offset_s or (0.0,) * H)
    return d.reshape(W * H, 3), o.reshape(W * H, 3), np.repeat(np.arange(W) / W, H), np.tile(offs, W)


def beam_directions(sensor: Sensor) -> np.ndarray:
    """(W * H, 3) unit ray directions in firing order (column-major), through the pixel centres (grid firing)."""
    H, W = sensor.H, sensor.W
    pitch = np.radians(sensor.fov_up - (np.arange(H) + 0.5) * sensor.fov / H)
    yaw = np.pi * (1.0 - 2.0 * (np.arange(W) + 0.5) / W)
    cp, sp = np.cos(pitch)[None, :], np.sin(pitch)[None, :]
    d = np.stack([np.cos(yaw)[:, None] * cp, np.sin(yaw)[:, None] * cp, np.broadcast_to(sp, (W, H))], axis=-1)
    return d.reshape(W * H, 3)


def _raycasting_scene(mesh: Mesh):  # -> o3d.t.geometry.RaycastingScene
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    if mesh.n_triangles:
        # Embree reads vertices by the triangles' indices unchecked: indices must lie within the vertices
        verts = native_array(mesh.vertices, "mesh vertices", dtype=np.float32, shape=(None, 3), finite=True)
        tris = native_array(mesh.triangles, "mesh triangles", dtype=np.uint32, shape=(None, 3))
        if tris.size and int(tris.max()) >= verts.shape[0]:
            raise InputError(None, f"mesh triangles index vertex {int(tris.max())} of {verts.shape[0]}")
        # open3d 0.20's stubs make Tensor's dtype and device required; at run time both default (from the array, CPU)
        scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))  # type: ignore[call-overload]
    return scene


class Simulator:
    """Renders scans of a :class:`Scene` as seen by ``sensor`` at ``rate`` Hz.

    ``sweep_motion``: cast every column from the pose at its own firing time (and actors per 1/32 of the sweep),
    giving per-point times; None: on when firing the sensor's table (rolling shutter), off for grid firing.
    ``firing``: 'sensor' (the beam table), 'grid' (pixel centres), 'auto' (the table when the sensor has one).
    """

    def __init__(
        self,
        scene: Scene,
        sensor: str | Sensor = "hdl64",
        *,
        rate: float = 10.0,
        noise: Noise | None = None,
        sweep_motion: bool | None = None,
        slices: int = 32,
        firing: str = "auto",
    ) -> None:
        self.scene = scene
        self.sensor = get_sensor(sensor)
        self.rate = float(rate)
        self.noise = Noise() if noise is None else noise
        if firing not in FIRINGS:
            raise ConfigError(f"firing must be one of {', '.join(FIRINGS)}")
        if firing == "auto":
            firing = "sensor" if self.sensor.beams is not None else "grid"
        self.firing = firing
        self.sweep_motion = (firing == "sensor") if sweep_motion is None else bool(sweep_motion)
        self.slices = slices if sensor_columns_divisible(self.sensor.W, slices) else 1
        self._origins: np.ndarray | None = None
        self._fire_frac: np.ndarray | None
        self._fire_offset: np.ndarray | None
        beams = self.sensor.beams
        if firing == "sensor":
            self.directions, origins, self._fire_frac, self._fire_offset = fired_rays(self.sensor)
            assert beams is not None  # fired_rays raised otherwise
            self._origins = np.ascontiguousarray(origins) if np.any(origins) else None
            self._pitch = np.radians(np.asarray(beams.elevation))
            self._col_offset = 0.0  # column m fires at m / W of the sweep
        else:
            self.directions = beam_directions(self.sensor)
            self._fire_frac = self._fire_offset = None
            self._pitch = np.arcsin(self.directions[: self.sensor.H, 2])  # beam elevations, top beam first
            self._col_offset = 0.5  # pixel centres
        azimuth = beams.azimuth if firing == "sensor" and beams is not None else ()
        self._yaw_margin = float(np.radians(np.abs(azimuth).max())) if azimuth else 0.0
        self._static = _raycasting_scene(scene.static)
        self._static_labels = (scene.static.instance.astype(np.uint32) << 16) | scene.static.semantic
        self._origin_inv = invert(scene.ego_pose(0.0))
        self._actors = ActorBatch(scene.actors, self.rate)
        # culling margin: the beams' azimuth offsets and the half-pixel shift of sensor firing (none for grid)
        self._actors.yaw_margin = self._yaw_margin + (np.pi / self.sensor.W if firing == "sensor" else 0.0)
        self._actor_triangles = np.ascontiguousarray(self._actors.triangles, dtype=np.uint32)
        # culling radius: actors farther than this from the sensor cannot be hit
        self._reach = self.sensor.max_range + max((a.radius for a in scene.actors), default=0.0) + 1.0

    def stamp(self, i: int) -> float:
        return i / self.rate

    def pose(self, i: int) -> np.ndarray:
        """Map <- LiDAR pose of scan i (the map frame is the LiDAR frame at t = 0: scan 0 has the identity)."""
        return self._map_pose(self.stamp(i), self.scene.ego_pose(self.stamp(i)))

    def _map_pose(self, stamp: float, world: np.ndarray) -> np.ndarray:
        return np.eye(4) if stamp == 0.0 else self._origin_inv @ world

    def render(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(points (N, 4) float32, labels (N,) uint32, pose (4, 4) float64) of scan i."""
        f = self.render_frame(i)
        return f.points, f.labels, f.pose

    def _cast_static(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """First hits of float32 rays (n, 6) in the static world: (t_hit, labels, albedo, normals)."""
        import open3d as o3d

        n = rays.shape[0]
        t_hit = np.empty(n, dtype=np.float32)
        prim = np.empty(n, dtype=np.uint32)
        normal = np.empty((n, 3), dtype=np.float32)
        for a in range(0, n, CAST_CHUNK):  # Open3D is faster per ray on moderate batches than on one huge one
            hit = self._static.cast_rays(o3d.core.Tensor(rays[a : a + CAST_CHUNK]))  # type: ignore[call-overload]
            t_hit[a : a + CAST_CHUNK] = hit["t_hit"].numpy()
            prim[a : a + CAST_CHUNK] = hit["primitive_ids"].numpy()
            normal[a : a + CAST_CHUNK] = hit["primitive_normals"].numpy()
        prim = np.where(np.isfinite(t_hit), prim, 0)
        return t_hit, self._static_labels[prim], self.scene.static.albedo[prim], normal

    def _cast_actors(self, rays, hits, t: float, pose: np.ndarray, col0: int, scan: int | None, state=None) -> None:
        """Replace ``hits`` (of rays of consecutive columns from ``col0``) where an actor at time t is closer."""
        import open3d as o3d

        if not self._actors.triangles.shape[0]:
            return
        t_hit, labels, albedo, normal = hits
        verts, dyn_labels, dyn_albedo, mask = self._actors.posed(
            t, pose, self.sensor.W, self._pitch, self._reach, scan, state
        )
        sel = np.nonzero(mask[col0 : col0 + rays.shape[0] // self.sensor.H].reshape(-1))[0]
        if not sel.size:
            return
        dyn = o3d.t.geometry.RaycastingScene()
        # open3d's stubs: Tensor(array) without dtype and device (see _raycasting_scene)
        dyn.add_triangles(
            o3d.core.Tensor(verts.astype(np.float32)),  # type: ignore[call-overload]
            o3d.core.Tensor(self._actor_triangles),  # type: ignore[call-overload]
        )
        dhit = dyn.cast_rays(o3d.core.Tensor(rays[sel]))  # type: ignore[call-overload]
        dt_hit = dhit["t_hit"].numpy()
        closer = dt_hit < t_hit[sel]
        idx = sel[closer]
        dprim = dhit["primitive_ids"].numpy()[closer]
        t_hit[idx] = dt_hit[closer]
        normal[idx] = dhit["primitive_normals"].numpy()[closer]
        labels[idx] = dyn_labels[dprim]
        albedo[idx] = dyn_albedo[dprim]

    def render_frame(self, i: int) -> Frame:
        """Scan i with its ground truth (see :class:`Frame`)."""
        stamp = self.stamp(i)
        H, W = self.sensor.H, self.sensor.W
        local = self.directions
        rays = np.empty((local.shape[0], 6), dtype=np.float32)
        world = self.scene.ego_pose(stamp)
        if not self.sweep_motion:
            make_rays(local, world[:3, :3], world[:3, 3], rays, self._origins)
            hits = self._cast_static(rays)
            self._cast_actors(rays, hits, stamp, world, 0, i)
            ray_time = None
        else:
            period = 1.0 / self.rate
            col_time = ((np.arange(W) + self._col_offset) / W - 0.5) * period
            Ts = self.scene.ego_pose(stamp + col_time)  # (W, 4, 4)
            Rs, ts = np.ascontiguousarray(Ts[:, :3, :3]), np.ascontiguousarray(Ts[:, :3, 3])
            make_rays_sweep(local, Rs, ts, H, rays, self._origins)
            hits = self._cast_static(rays)
            per = W // self.slices
            t_mid = stamp + col_time.reshape(self.slices, per).mean(axis=1)
            xy, heading = self._actors.states_at(t_mid)
            for k in range(self.slices):
                rs = slice(k * per * H, (k + 1) * per * H)
                part = tuple(h[rs] for h in hits)  # views: the actors' hits are written into ``hits``
                state = (xy[:, k], heading[:, k])
                self._cast_actors(rays[rs], part, float(t_mid[k]), Ts[k * per + per // 2], k * per, None, state)
            ray_time = np.repeat(col_time, H)
            if self._fire_offset is not None:
                ray_time = ray_time + self._fire_offset  # each beam's own instant within its column's firing
        return self._finish(i, stamp, world, *hits, rays, ray_time)

    def _finish(self, i, stamp, world, t_hit, labels, albedo, normal, rays, ray_time) -> Frame:
        nz = self.noise
        n_rays = t_hit.shape[0]
        key = np.random.SeedSequence([self.scene.seed, int(i), 7]).generate_state(1, np.uint64)[0]
        params = np.array(
            [nz.range_std, nz.dropout, nz.dark_dropout, nz.dark, nz.far_dropout, nz.intensity_std,
             self.sensor.max_range, max(self.sensor.min_range, 0.5)]
        )  # fmt: skip
        points = np.empty((n_rays, 4), dtype=np.float32)
        ray = np.empty(n_rays, dtype=np.int64)
        n = sensor_model(t_hit, normal, rays, albedo, key, self.directions, params, points, ray, self._origins)
        ray = ray[:n]
        return Frame(
            points=points[:n],
            labels=labels[ray],
            pose=self._map_pose(stamp, world),
            world_pose=world,
            stamp=stamp,
            point_times=None if ray_time is None else ray_time[ray],
            ray=ray,
            hit_range=t_hit[ray].astype(np.float64),
        )


def sensor_columns_divisible(W: int, slices: int) -> bool:
    return slices > 0 and W % slices == 0
