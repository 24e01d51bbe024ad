"""3-D region growing of moving points (issue 10, sparse beam tables): judged by a brute-force breadth-first
search over all pairwise distances, written apart from the grid search it uses."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.detect import GeometricParams
from sgmos_tools.detect.grow import grow_3d
from sgmos_tools.errors import ConfigError


def _bfs(xyz: np.ndarray, seeds: np.ndarray, open_: np.ndarray, radius: float, steps: int) -> np.ndarray:
    d = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=-1)
    reached = seeds.copy()
    frontier = seeds.copy()
    for _ in range(steps):
        nxt = open_ & ~reached & (d[frontier] <= radius).any(axis=0)
        reached |= nxt
        frontier = nxt
    return reached & ~seeds


def test_grow_3d_crosses_a_beam_gap_but_not_a_closed_point_or_a_wider_gap():
    # a post seen by beams 0.4 m apart (a sparse table at range): pixel adjacency skips no row, metres do
    z = np.array([0.0, 0.4, 0.8, 1.2, 2.5])  # the last one 1.3 m above: beyond reach
    xyz = np.c_[np.zeros(5), np.zeros(5), z]
    seeds = np.array([True, False, False, False, False])
    open_ = np.ones(5, dtype=bool)
    assert grow_3d(xyz, seeds, open_, radius=0.5, steps=3).tolist() == [False, True, True, True, False]
    assert grow_3d(xyz, seeds, open_, radius=0.5, steps=1).tolist() == [False, True, False, False, False]
    open_[2] = False  # confirmed static (or level ground): the chain stops there
    assert grow_3d(xyz, seeds, open_, radius=0.5, steps=3).tolist() == [False, True, False, False, False]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_grow_3d_matches_brute_force_search(seed):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-3.0, 3.0, size=(400, 3))
    seeds = rng.random(400) < 0.02
    open_ = rng.random(400) < 0.7
    got = grow_3d(xyz, seeds, open_, radius=0.6, steps=3)
    want = _bfs(xyz, seeds, open_, 0.6, 3)
    assert got.any() and np.array_equal(got, want)


def test_grow_3d_parameters_are_checked():
    with pytest.raises(ConfigError, match="grow_radius"):
        GeometricParams(grow_radius=-0.1)
    with pytest.raises(ConfigError, match="static_from"):
        GeometricParams(static_from=0)
    assert GeometricParams(vote_from=(1, 3)).static_from == 5  # its band is then the widest below it (3)
