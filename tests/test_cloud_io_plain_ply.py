"""read_cloud's direct path for the float32 binary PLY that build-map writes gives what Open3D reads; any other
layout goes to Open3D."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.mapping.cloud_io import _plain_ply, read_cloud, write_cloud


def _open3d(path):
    import open3d as o3d

    pc = o3d.t.io.read_point_cloud(str(path))
    return pc.point.positions.numpy().astype(np.float64), pc.point.intensity.numpy().reshape(-1).astype(np.float64)


def test_plain_ply_reads_as_open3d(tmp_path) -> None:
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(5000, 3)) * [50, 50, 3] + [1000.0, -200.0, 0.0]
    path = tmp_path / "map.ply"
    write_cloud(path, xyz, rng.random(5000))
    head = path.read_bytes()[:400]
    assert _plain_ply(path, head) is not None  # the direct path is taken for build-map's files
    got_xyz, got_int = read_cloud(path)
    want_xyz, want_int = _open3d(path)
    np.testing.assert_array_equal(got_xyz, want_xyz)
    np.testing.assert_array_equal(got_int, want_int)
    assert got_xyz.shape == (5000, 3)


@pytest.mark.parametrize(
    "header",
    [
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
        "property double z\nend_header\n",
        "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nend_header\n",
        "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n",  # 3 vertices announced, 2 stored: the size does not match
    ],
)
def test_other_layouts_are_left_to_open3d(tmp_path, header: str) -> None:
    path = tmp_path / "m.ply"
    body = np.arange(6, dtype="<f4").tobytes() if "ascii" not in header else b"0 1 2\n3 4 5\n"
    path.write_bytes(header.encode() + body)
    assert _plain_ply(path, path.read_bytes()[:400]) is None
