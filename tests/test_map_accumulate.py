"""build-map's library parts on their own: which points select_moving drops, what MapAccumulator keeps and
removes (per point, by vote, at voxel 0), and the files write_clouds gives back."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sgmos_tools.mapping.accumulate import MapAccumulator, write_clouds
from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.mapping.moving import select_moving

XYZ = np.array([[1.0, 0.0, 0.0], [5.0, 0.0, 0.0], [1.05, 0.0, 0.0], [9.0, 0.0, 0.0]])
ALL = np.ones(4, dtype=bool)


def labels(*values: int) -> np.ndarray:
    return np.array(values, dtype=np.uint32)


def test_moving_points_are_the_labels_moving_classes_within_the_valid_ones() -> None:
    valid = np.array([True, False, True, True])
    got = select_moving(labels(252, 251, 40, 40), valid, XYZ)
    assert got.moving.tolist() == [True, False, False, False]  # 251 is moving but not valid
    assert got.classes is None and (got.spared, got.dilated, got.no_semantics) == (0, 0, False)


def test_movable_only_spares_classes_that_cannot_move() -> None:
    got = select_moving(labels(252, 251, 40, 40), ALL, XYZ, movable_only=True)
    assert got.moving.tolist() == [True, False, False, False] and got.spared == 1  # 251 names no movable class


def test_movable_only_judges_by_the_semantics_given_and_flags_labels_without_classes() -> None:
    mos_only = labels(251, 251, 9, 9)
    got = select_moving(mos_only, ALL, XYZ, movable_only=True, semantics=labels(252, 40, 40, 40))
    assert got.moving.tolist() == [True, False, False, False] and got.spared == 1
    bare = select_moving(mos_only, ALL, XYZ, movable_only=True)
    assert bare.no_semantics and bare.spared == 0 and bare.moving.tolist() == [True, True, False, False]


def test_dilation_drops_valid_static_points_near_moving_ones() -> None:
    got = select_moving(labels(252, 40, 40, 40), ALL, XYZ, dilate=0.1)
    assert got.moving.tolist() == [True, False, True, False] and got.dilated == 1
    assert got.labelled.tolist() == [True, False, False, False]  # what --dilate-world measures from: no cascade
    invalid_near = np.array([True, True, False, True])
    assert select_moving(labels(252, 40, 40, 40), invalid_near, XYZ, dilate=0.1).dilated == 0


def test_classes_come_from_the_semantics_when_given() -> None:
    got = select_moving(labels(251, 9, 9, 9), ALL, XYZ, classes=True, semantics=labels(252 | (7 << 16), 40, 44, 48))
    assert got.classes is not None and got.classes.dtype == np.uint16 and got.classes.tolist() == [252, 40, 44, 48]


def scan(*points: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    xyz = np.array(points, dtype=np.float64)
    return xyz, np.arange(len(points), dtype=np.float64)


def test_voxel_map_keeps_static_means_and_counts_moving_voxels() -> None:
    acc = MapAccumulator(1.0)
    xyz, inten = scan((0.2, 0.2, 0.2), (0.4, 0.4, 0.4), (5.5, 0.5, 0.5))
    acc.add(xyz, inten, np.array([False, False, True]), None)
    clouds = acc.clouds(removed=True, removed_classes=False)
    np.testing.assert_allclose(clouds.map_xyz, [[0.3, 0.3, 0.3]])
    np.testing.assert_allclose(clouds.map_intensity, [0.5])
    np.testing.assert_allclose(clouds.removed_xyz, [[5.5, 0.5, 0.5]])
    assert clouds.n_removed == 1 and clouds.attributes is None and clouds.removed_class is None
    unseen = MapAccumulator(1.0)
    unseen.add(xyz, inten, np.array([False, False, True]), None)
    quiet = unseen.clouds(removed=False, removed_classes=False)
    assert quiet.n_removed == 1 and quiet.removed_xyz.shape == (0, 3)  # counted, not built


def test_a_vote_keeps_or_removes_a_voxel_with_all_its_points() -> None:
    def voted(share: float) -> int:
        acc = MapAccumulator(1.0, vote=share, attributes=True)
        for moving in (True, False, False):  # seen moving once, static twice
            xyz, inten = scan((0.5, 0.5, 0.5))
            acc.add(xyz, inten, np.array([moving]), None)
        clouds = acc.clouds(removed=False, removed_classes=False)
        if clouds.map_xyz.shape[0]:
            assert clouds.attributes is not None
            assert clouds.attributes["scans_seen"].tolist() == [3]
            np.testing.assert_allclose(clouds.attributes["moving_share"], [1 / 3], rtol=1e-6)
        return int(clouds.map_xyz.shape[0])

    assert voted(0.5) == 1  # 2 static votes > 0.5 x 3
    assert voted(0.7) == 0  # 2 static votes <= 0.7 x 3


def test_raw_map_keeps_every_point_and_the_removed_classes() -> None:
    acc = MapAccumulator(0.0)
    assert acc.grid is None and acc.grid_voxel is None
    xyz, inten = scan((0.2, 0.2, 0.2), (0.4, 0.4, 0.4), (5.5, 0.5, 0.5))
    acc.add(xyz, inten, np.array([False, True, False]), np.array([40, 252, 44], dtype=np.uint16))
    clouds = acc.clouds(removed=True, removed_classes=True)
    assert clouds.map_xyz.dtype == np.float32
    np.testing.assert_allclose(clouds.map_xyz, xyz[[0, 2]], rtol=1e-6)
    np.testing.assert_allclose(clouds.removed_xyz, xyz[[1]], rtol=1e-6)
    assert clouds.n_removed == 1 and clouds.removed_class is not None and clouds.removed_class.tolist() == [252]
    with_votes = MapAccumulator(0.0, vote=0.5)
    assert with_votes.grid_voxel == 0.1  # votes at voxel 0 count on a 0.1 m grid


def test_written_clouds_read_back(tmp_path: Path) -> None:
    acc = MapAccumulator(1.0)
    xyz, inten = scan((0.5, 0.5, 0.5), (5.5, 0.5, 0.5))
    acc.add(xyz, inten, np.array([False, True]), np.array([40, 252], dtype=np.uint16))
    clouds = acc.clouds(removed=True, removed_classes=True)
    write_clouds(clouds, tmp_path / "m.pcd", dynamic_out=tmp_path / "d.ply", preview=tmp_path / "p.png")
    m_xyz, m_i = read_cloud(tmp_path / "m.pcd")
    d_xyz, _ = read_cloud(tmp_path / "d.ply")
    np.testing.assert_allclose(m_xyz, [[0.5, 0.5, 0.5]], rtol=1e-6)
    assert m_i is not None and m_i.tolist() == [0.0]
    np.testing.assert_allclose(d_xyz, [[5.5, 0.5, 0.5]], rtol=1e-6)
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
