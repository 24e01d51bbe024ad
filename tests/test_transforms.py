"""transform_points: R p + t for every point, in float64, the same on every machine."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.geometry import invert, transform_points


def _pose(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T = np.eye(4)
    T[:3, :3] = q * np.sign(np.linalg.det(q))
    T[:3, 3] = rng.uniform(-300.0, 300.0, 3)
    return T


def test_each_point_is_r_p_plus_t_summed_left_to_right() -> None:
    T = _pose(1)
    pts = np.random.default_rng(2).normal(size=(500, 3)) * [40.0, 40.0, 3.0]
    got = transform_points(T, pts)
    for (x, y, z), row in zip(pts.tolist(), got, strict=True):  # plain Python floats: IEEE doubles, no FMA
        want = [T[k, 0] * x + T[k, 1] * y + T[k, 2] * z + T[k, 3] for k in range(3)]
        assert row.tolist() == want
    np.testing.assert_allclose(transform_points(invert(T), got), pts, atol=1e-9)


def test_dtypes_columns_and_shapes() -> None:
    T = _pose(3)
    pts = np.random.default_rng(4).normal(size=(64, 4)) * 10.0  # x y z intensity: the extra column is ignored
    want = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(transform_points(T, pts), want, rtol=0, atol=1e-11)
    f32 = transform_points(T, pts.astype(np.float32))
    assert f32.dtype == np.float32
    np.testing.assert_allclose(f32, (pts.astype(np.float32)[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]),
                               rtol=1e-6)  # fmt: skip
    assert transform_points(T, pts[::2]).shape == (32, 3)  # a strided view
    assert transform_points(T, np.arange(6).reshape(2, 3)).dtype == np.float64  # integers: float64 out
    assert transform_points(T, np.zeros((0, 3))).shape == (0, 3)
    with pytest.raises(ValueError):
        transform_points(T[:3], pts)
    with pytest.raises(ValueError):
        transform_points(T, pts[:, :2])
