"""Simulator ground truth: every point is its ray's hit, labels match the actors, paths and the moving rule."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from sgmos_tools.projection import project
from sgmos_tools.sim import Noise, Simulator, build_scene
from sgmos_tools.sim.materials import CAR, MOVING_TWIN
from sgmos_tools.sim.meshes import Mesh
from sgmos_tools.sim.trajectories import Path, keyframe_profile, lane, offset_polyline

SENSOR = "hdl64-512"


@pytest.fixture(scope="module")
def scene():
    return build_scene(0, duration=12.0)


@pytest.fixture(scope="module")
def exact(scene):
    return Simulator(scene, SENSOR, noise=Noise.off())


@pytest.fixture(scope="module")
def noisy(scene):
    return Simulator(scene, SENSOR)


def _o3d_scene(mesh: Mesh) -> o3d.t.geometry.RaycastingScene:
    s = o3d.t.geometry.RaycastingScene()
    s.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.triangles.astype(np.uint32))
    )
    return s


def _world(frame) -> np.ndarray:
    xyz = frame.points[:, :3].astype(np.float64)
    return xyz @ frame.world_pose[:3, :3].T + frame.world_pose[:3, 3]


def test_noise_free_points_lie_on_the_surface_their_ray_hits(scene, exact):
    f = exact.render_frame(7)
    r = np.linalg.norm(f.points[:, :3].astype(np.float64), axis=1)
    np.testing.assert_allclose(r, f.hit_range, rtol=1e-6, atol=1e-5)
    # an independent cast of the same rays into the whole world (static + actors at that time)
    world = _o3d_scene(scene.world_mesh(f.stamp))
    dirs = exact.directions[f.ray] @ f.world_pose[:3, :3].T
    rays = np.concatenate([np.broadcast_to(f.world_pose[:3, 3], dirs.shape), dirs], axis=1).astype(np.float32)
    t_hit = world.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    np.testing.assert_allclose(r, t_hit, rtol=1e-5, atol=2e-4)
    dist = world.compute_distance(o3d.core.Tensor(_world(f).astype(np.float32))).numpy()
    # float32 Embree: exact to ~1e-5 m, a few mm only at grazing hits on curbs and thin poles
    assert np.percentile(dist, 99) < 1e-4 and dist.max() < 1e-2


def test_noisy_range_is_the_hit_plus_bounded_noise_along_the_ray(noisy):
    f = noisy.render_frame(3)
    r = np.linalg.norm(f.points[:, :3].astype(np.float64), axis=1)
    err = r - f.hit_range
    assert np.abs(err).max() <= 3 * noisy.noise.range_std + 1e-4
    # measured std / range_std over frames 3-6: 1.0024, 1.0017, 0.9962, 0.9977 (~31,700 points each, so the
    # estimate's own noise is 1 / sqrt(2 N) = 0.4 %); the band is five times that
    assert err.std() == pytest.approx(noisy.noise.range_std, rel=0.02)
    unit = f.points[:, :3] / r[:, None]
    np.testing.assert_allclose(unit, noisy.directions[f.ray], atol=1e-5)
    assert ((f.points[:, 3] >= 0) & (f.points[:, 3] <= 1)).all()
    assert r.max() <= noisy.sensor.max_range + 0.1
    # dropouts: fewer points than noise-free hits
    exact = Simulator(noisy.scene, SENSOR, noise=Noise.off()).render_frame(3)
    assert 0.9 * exact.points.shape[0] < f.points.shape[0] < exact.points.shape[0]


def test_every_point_projects_into_its_own_rays_pixel(noisy):
    f = noisy.render_frame(5)
    proj = project(f.points, noisy.sensor)
    H = noisy.sensor.H
    np.testing.assert_array_equal(proj.row, f.ray % H)
    np.testing.assert_array_equal(proj.col, f.ray // H)
    assert (proj.index >= 0).mean() > 0.9


def test_moving_points_lie_on_moving_actors_and_parked_cars_are_static(scene, exact):
    seen_moving, seen_parked = 0, 0
    for i in (0, 30, 60, 90, 110):
        f = exact.render_frame(i)
        sem, inst = f.labels & 0xFFFF, f.labels >> 16
        world = _world(f)
        moving = sem >= 252
        assert (sem[moving] <= 254).all()
        for k in np.unique(inst[moving]):
            actor = scene.actor(int(k))
            assert actor.moving(f.stamp)
            assert set(np.unique(sem[inst == k])) == {MOVING_TWIN[actor.semantic]}
            mesh = actor.shape.transformed(actor.pose(f.stamp))
            d = _o3d_scene(mesh).compute_distance(o3d.core.Tensor(world[inst == k].astype(np.float32))).numpy()
            assert d.max() < 2e-3, (i, k)
            seen_moving += 1
        for k in np.unique(inst[~moving & (inst >= 10_000)]):
            assert not scene.actor(int(k)).moving(f.stamp)
        parked = np.isin(inst, np.fromiter(scene.parked, dtype=np.uint32))
        assert (sem[parked] == CAR).all()
        seen_parked += int(parked.sum())
        # points of stuff classes carry no instance
        assert (inst[(sem == 40) | (sem == 50)] == 0).all()
    assert seen_moving >= 15
    assert seen_parked > 1000


def test_moving_actors_are_in_view_near_the_ego(exact):
    counts = []
    for i in range(0, 120, 12):
        f = exact.render_frame(i)
        r = np.linalg.norm(f.points[:, :3], axis=1)
        sem, inst = f.labels & 0xFFFF, f.labels >> 16
        near = (sem >= 252) & (r > 5) & (r < 40)
        _, n = np.unique(inst[near], return_counts=True)
        counts.append(int((n >= 10).sum()))
    assert min(counts) >= 2 and np.mean(counts) >= 4, counts


def test_scene_has_every_kind_of_motion(scene):
    motions = {(a.kind, a.motion) for a in scene.actors}
    for want in [("car", "oncoming"), ("car", "stop-and-go"), ("cyclist", "slow"), ("pedestrian", "slow"),
                 ("pedestrian", "stop-and-go"), ("pedestrian", "crossing"), ("pedestrian", "standing")]:  # fmt: skip
        assert want in motions
    slow = [a for a in scene.actors if a.kind == "pedestrian" and a.motion == "slow"]
    assert all(0.3 < float(a.trajectory.profile.speed(5.0)) < 0.7 for a in slow)
    # the moving rule: a stop-and-go walker is static while it stands, moving before and after
    sg = next(a for a in scene.actors if a.kind == "pedestrian" and a.motion == "stop-and-go")
    states = {sg.moving(t) for t in np.arange(0.0, 12.0, 0.1)}
    assert states == {True, False}
    # the ego turns and changes speed
    heading = np.unwrap(scene.ego.xy_heading(np.arange(0, 12.0, 0.1))[1])
    assert np.ptp(heading) > np.pi / 3
    v = scene.ego.profile.speed(np.arange(0.5, 12.0, 0.1))
    assert v.max() - v.min() > 4.0


def test_same_seed_same_world_other_seed_other_world():
    a, b, c = build_scene(3, duration=5), build_scene(3, duration=30), build_scene(4, duration=5)
    np.testing.assert_array_equal(a.static.vertices, b.static.vertices)
    np.testing.assert_array_equal(a.ego_pose(np.arange(0, 5, 0.1)), b.ego_pose(np.arange(0, 5, 0.1)))
    assert a.static.vertices.shape != c.static.vertices.shape or not np.array_equal(
        a.static.vertices, c.static.vertices
    )


def test_path_arc_length_position_and_heading_agree():
    centre = np.array([[20.0, 0.0], [70.0, 0.0], [70.0, 70.0], [0.0, 70.0], [0.0, 0.0]])
    for path in (Path(centre, 9.0, closed=True), lane(centre, 1.75, 9.0, closed=True),
                 Path(np.array([[0.0, 0.0], [5.0, 0.0], [5.0, -5.0]]), 0.8)):  # fmt: skip
        s = np.linspace(0.0, path.length, 20001)
        xy, heading = path.evaluate(s)
        step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        np.testing.assert_allclose(step, s[1] - s[0], rtol=1e-6)  # unit speed, no jumps between segments
        direction = np.arctan2(np.diff(xy[:, 1]), np.diff(xy[:, 0]))
        np.testing.assert_allclose(np.angle(np.exp(1j * (direction - heading[:-1]))), 0.0, atol=1e-3)
    prof = keyframe_profile([0.0, 2.0, 3.0], [1.0, 1.0, 0.0], 5.0, 10.0)
    assert prof.at(0.0) == pytest.approx(5.0)
    assert prof.at(10.0) == pytest.approx(5.0 + 2.0 + 0.5, abs=1e-6)
    assert prof.at(20.0) == pytest.approx(prof.at(10.0))  # halted: stays


def test_offset_polyline_shifts_right_and_refuses_a_single_open_point():
    # heading +x, so "right" is -y; the ends of an open polyline shift along their one segment's normal
    np.testing.assert_allclose(offset_polyline(np.array([[0.0, 0.0], [10.0, 0.0]]), 2.0, False), [[0, -2], [10, -2]])
    with pytest.raises(ValueError, match="at least two points"):
        offset_polyline(np.array([[3.0, 4.0]]), 1.0, False)


def test_sweep_motion_gives_point_times_and_exact_static_hits(scene):
    sim = Simulator(scene, SENSOR, noise=Noise.off(), sweep_motion=True)
    f = sim.render_frame(20)
    assert f.point_times is not None
    assert f.point_times.min() >= -0.05 and f.point_times.max() <= 0.05
    assert np.all(np.diff(f.point_times) >= 0)  # firing order
    static = (f.labels >> 16) == 0
    xyz = f.points[static, :3].astype(np.float64)
    poses = scene.ego_pose(f.stamp + f.point_times[static])
    world = np.einsum("nij,nj->ni", poses[:, :3, :3], xyz) + poses[:, :3, 3]
    d = _o3d_scene(scene.static).compute_distance(o3d.core.Tensor(world.astype(np.float32))).numpy()
    assert np.percentile(d, 99) < 1e-4 and d.max() < 1e-2
    # without sweep motion the same points would be off by the ego's motion over the sweep
    world0 = xyz @ f.world_pose[:3, :3].T + f.world_pose[:3, 3]
    d0 = _o3d_scene(scene.static).compute_distance(o3d.core.Tensor(world0.astype(np.float32))).numpy()
    assert d0.max() > 0.05


def test_culling_rays_for_actors_changes_nothing(scene):
    """Only rays that may hit an actor are cast against the actors; casting all of them gives the same scan."""
    culled = Simulator(scene, SENSOR)
    full = Simulator(scene, SENSOR)
    posed = full._actors.posed

    def everything(*args, **kwargs):
        verts, labels, albedo, mask = posed(*args, **kwargs)
        return verts, labels, albedo, np.ones_like(mask)

    full._actors.posed = everything
    for i in (0, 33, 66, 99, 119):
        a, b = culled.render_frame(i), full.render_frame(i)
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.labels, b.labels)


def test_a_car_waiting_behind_the_ego_is_static_while_it_waits(scene, exact):
    car = next(a for a in scene.actors if a.kind == "car" and a.motion == "stop-and-go")
    frames = np.arange(0, 120)
    moving = np.array([car.moving(i / 10) for i in frames])
    assert moving.any() and not moving.all()
    for i in (frames[~moving][len(frames[~moving]) // 2], frames[moving][0]):
        f = exact.render_frame(int(i))
        sem = f.labels[(f.labels >> 16) == car.instance] & 0xFFFF
        assert sem.size > 50
        assert set(sem.tolist()) == ({252} if moving[i] else {10})
