"""Every call into native code checks its arrays in Python first (issue 11, item 4): a bad array is a one-line
InputError, never an out-of-bounds kernel, a Sophus abort or an Open3D search on NaN."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.errors import InputError
from sgmos_tools.native.guards import native_array, positive, same_length


def test_native_array_gives_contiguous_arrays_of_the_kernel_dtype():
    a = np.arange(12, dtype=np.float64).reshape(4, 3)[::2]  # a strided view
    out = native_array(a, "pts", dtype=np.float32, shape=(None, 3))
    assert out.flags.c_contiguous and out.dtype == np.float32
    np.testing.assert_array_equal(out, a)


@pytest.mark.parametrize(
    ("a", "shape", "finite", "msg"),
    [
        (np.zeros((5, 4)), (None, 3), False, "shape (N, 3) expected, got (5, 4)"),
        (np.zeros(5), (None, 3), False, "shape (N, 3) expected, got (5,)"),
        (np.array([[1.0, np.nan, 0.0]]), (None, 3), True, "1 non-finite values"),
        (np.array(["a", "b"]), (None,), False, "numeric array expected"),
    ],
)
def test_native_array_refuses_what_a_kernel_would_misread(a, shape, finite, msg):
    with pytest.raises(InputError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        native_array(a, "pts", dtype=np.float64, shape=shape, finite=finite)


def test_lengths_and_sizes():
    assert same_length("x", np.zeros(3), np.zeros((3, 2))) == 3
    with pytest.raises(InputError, match="different lengths"):
        same_length("x", np.zeros(3), np.zeros(4))
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(InputError, match="finite positive"):
            positive(bad, "radius")


def test_region_growing_refuses_images_of_different_shapes():
    from sgmos_tools.detect.grow import grow_region

    r = np.ones((4, 8), np.float32)
    with pytest.raises(InputError, match="region growing seeds"):
        grow_region(r, np.zeros((4, 7), bool), np.zeros((4, 8), bool), tau0=0.1, rel=0.01, steps=0)


def test_visibility_refuses_a_range_image_of_another_sensor_and_a_nan_pose():
    from sgmos_tools.detect.visibility import classify
    from sgmos_tools.sensors import get_sensor

    s = get_sensor("vlp16")
    kw = dict(half_rows=1, half_cols=1, tau0=0.1, tau_rel=0.01, beam_scale=1.0, max_incidence=1.4)
    kw |= dict(default_incidence=0.5, ego_range=2.0)
    xyz, normals, active = np.ones((3, 3)), np.zeros((3, 3), np.float32), np.ones(3, bool)
    with pytest.raises(InputError, match="visibility range image"):
        classify(xyz, normals, active, np.eye(4), np.ones((32, 1024), np.float32), s, **kw)
    with pytest.raises(InputError, match="visibility pose"):
        classify(xyz, normals, active, np.full((4, 4), np.nan), np.ones((16, 1024), np.float32), s, **kw)
    with pytest.raises(InputError, match="visibility normals"):
        classify(xyz, normals[:2], active, np.eye(4), np.ones((16, 1024), np.float32), s, **kw)
    out = classify(xyz, normals, active, np.eye(4), np.ones((16, 1024), np.float32), s, **kw)
    assert out.shape == (3,)


def test_voxel_grid_refuses_nan_points_and_mismatched_flags():
    from sgmos_tools.mapping.voxel_grid import VoxelGrid

    g = VoxelGrid(0.1)
    with pytest.raises(InputError, match="map points: 1 non-finite"):
        g.add(np.array([[0.0, 0.0, np.nan]]), np.zeros(1), np.zeros(1, bool))
    with pytest.raises(InputError, match="different lengths"):
        g.add(np.zeros((2, 3)), np.zeros(2), np.zeros(3, bool))
    assert len(g) == 0


def test_radius_searches_refuse_nan_points_and_a_bad_radius():
    from sgmos_tools.mapping.neighbours import RadiusIndex

    with pytest.raises(InputError, match="search points"):
        RadiusIndex(np.array([[0.0, np.nan, 0.0]]), 0.05)
    with pytest.raises(InputError, match="search radius"):
        RadiusIndex(np.zeros((2, 3)), 0.0)
    idx = RadiusIndex(np.zeros((2, 3)), 0.05)
    # a non-finite query has no neighbour: answered False, never handed to the kernel (tests/test_neighbours.py)
    assert idx.within(np.array([[np.inf, 0.0, 0.0]])).tolist() == [False]
    assert idx.within(np.array([[0.0, 0.0, 0.01], [1.0, 0.0, 0.0]])).tolist() == [True, False]


def test_a_map_file_with_nan_positions_is_refused_by_name(tmp_path):
    from sgmos_tools.mapping.cloud_io import read_cloud, write_cloud

    path = tmp_path / "nan.ply"
    write_cloud(path, np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 2.0]]), np.zeros(2))
    with pytest.raises(InputError, match=r"nan\.ply: map positions must be finite"):
        read_cloud(path)


def test_kiss_icp_never_gets_nan_points_or_times():
    """NaN points are dropped before the C++; a scan with nothing finite carries the motion (no native call)."""
    from robust_fixtures import room_scan

    from sgmos_tools.ingest.odometry import KissOdometry
    from sgmos_tools.sensors import get_sensor

    odom = KissOdometry(get_sensor("vlp16"))
    pts, sweep = room_scan(0)
    odom.register(pts, sweep)
    bad = pts.copy()
    bad[:, 0] = np.nan
    pose = odom.register(bad, sweep)
    assert np.isfinite(pose).all() and len(odom.poses) == 2
    with pytest.raises(InputError, match="point times for"):
        odom.register(pts, sweep[:10])


def test_a_mesh_whose_triangles_index_missing_vertices_is_refused():
    from sgmos_tools.sim.lidar import _raycasting_scene
    from sgmos_tools.sim.meshes import Mesh

    one = np.zeros(1)
    tris = np.array([[0, 1, 3]])
    mesh = Mesh(np.zeros((3, 3), np.float32), tris, one, one, one, one)
    with pytest.raises(InputError, match="index vertex 3 of 3"):
        _raycasting_scene(mesh)
