"""The association of `asa.asa` compiled for the CPU (numba): the same winners without the torch passes
(float64 transform, projection, two scatter-reduces, masks), for `segment --model` on a CPU where they cost about
a tenth of a network pass.

Each source pixel is moved in float64 in the torch form's order of operations (x T[i, 0] + y T[i, 1] + z T[i, 2]
+ T[i, 3]) and projected by the projection's one formula (its vectorised form with libm near pixel edges, as the
projection kernel does, or the beam form), so every target pixel is the one torch finds; a serial pass keeps the
nearest source and, on an exact range tie, the lowest source index, the rule of `asa_targets`. Tested equal to the
torch form and judged by the brute-force reference of the ASA tests (tests/test_asa_compiled.py).
"""

from __future__ import annotations

import numpy as np
import torch

from ..native.jit import numba
from ..projection.beams import table_args
from ..projection.numba_beams import _pixel as _beam_pixel
from ..projection.numba_fast import fast_uv, floor_uv, pixel_libm
from ..sensors.model import Sensor
from .asa_grid import check_grid

NEAR_EDGE = -2  # target marker of a source the vectorised pass leaves to libm


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _moved(xyz: np.ndarray, i: int, T: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Source pixel i after T, in the torch form's float64 steps; ``xyz`` flat (3 * n,), so the three reads have
    constant strides and LLVM vectorises the loops over i."""
    n = xyz.shape[0] // 3
    x, y, z = np.float64(xyz[i]), np.float64(xyz[n + i]), np.float64(xyz[2 * n + i])
    return (
        T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3],
        T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3],
        T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3],
    )


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _keep(best: np.ndarray, source_of: np.ndarray, t: int, r: float, i: int) -> None:  # pragma: no cover
    """Source i with range r competes for target t: the nearer wins; on a tie the one seen first (lower index)."""
    if r < best[t]:  # best starts at +inf; a winner's range is finite
        best[t] = r
        source_of[t] = i


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sources_uniform(
    xyz: np.ndarray, valid: np.ndarray, T: np.ndarray, grid: tuple, source_of: np.ndarray
) -> None:  # pragma: no cover - compiled
    """source_of[target] = the winning source pixel of each target pixel (-1: none) in the uniform projection;
    grid = (fov_up, fov_down, H, W, min_range, max_range). A vectorised pass projects every source; one within a
    hair of a pixel edge is projected again with libm, so every target is the formula's (as in
    projection/numba_kernel.py)."""
    up, down, H, W, lo, hi = grid
    n = H * W
    rng = np.empty(n, dtype=np.float64)
    target = np.empty(n, dtype=np.int64)
    for i in range(n):
        x, y, z = _moved(xyz, i, T)
        r, v, u, ok = fast_uv(x, y, z, up, down, H, W, lo, hi)
        row, col, near = floor_uv(v, u, H, W)
        rng[i] = r
        target[i] = (NEAR_EDGE if near else row * W + col) if ok & valid[i] else -1
    best = np.full(n, np.inf)
    source_of[:] = -1
    for i in range(n):
        t = target[i]
        if t == NEAR_EDGE:
            x, y, z = _moved(xyz, i, T)
            r, row_f, col_f, ok = pixel_libm(x, y, z, up, down, H, W, lo, hi)
            if not ok:
                continue
            t = int(row_f) * W + int(col_f)
            rng[i] = r
        if t >= 0:
            _keep(best, source_of, t, rng[i], i)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sources_beams(
    xyz: np.ndarray, valid: np.ndarray, T: np.ndarray, tables: tuple, grid: tuple, source_of: np.ndarray
) -> None:  # pragma: no cover - compiled
    """As `_sources_uniform` in a sensor's beam projection (no ring: the beam by elevation); tables as
    `projection.beams.table_args`, grid = (H, W, min_range, max_range)."""
    boundaries, azimuth, shift, ring_to_row, origin, lidar_z = tables
    H, W, lo, hi = grid
    best = np.full(H * W, np.inf)
    source_of[:] = -1
    for i in range(H * W):
        if valid[i]:
            x, y, z = _moved(xyz, i, T)
            r, row, col, ok = _beam_pixel(x, y, z, -1.0, boundaries, azimuth, shift, ring_to_row, origin, lidar_z,
                                          H, W, lo, hi)  # fmt: skip
            if ok:
                _keep(best, source_of, int(row) * W + int(col), r, i)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gather(features: np.ndarray, source_of: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """out[c, t] = features[c, source_of[t]], 0 where no source landed."""
    for c in range(features.shape[0]):
        for t in range(source_of.shape[0]):
            s = source_of[t]
            out[c, t] = features[c, s] if s >= 0 else 0.0


def asa_sources(
    xyz_prev: torch.Tensor, valid_prev: torch.Tensor, T_prev_to_cur: torch.Tensor, sensor: Sensor
) -> np.ndarray:
    """(B, H * W) int64: for each target pixel of the current grid the source pixel of the previous image that
    wins it, or -1 (the inverse of `asa.asa_targets`). CPU tensors of the shapes `asa` takes."""
    check_grid(xyz_prev, T_prev_to_cur, sensor)  # the kernels index by these shapes
    B, _, H, W = xyz_prev.shape
    xyz = xyz_prev.detach().reshape(B, 3 * H * W).numpy()
    valid = valid_prev.reshape(B, H * W).numpy()
    T = T_prev_to_cur.detach().to(torch.float64).numpy()
    out = np.empty((B, H * W), dtype=np.int64)
    lo, hi = float(sensor.min_range), float(sensor.max_range)
    for b in range(B):
        x, v, Tb = np.ascontiguousarray(xyz[b]), np.ascontiguousarray(valid[b]), np.ascontiguousarray(T[b])
        if sensor.projection == "uniform":
            _sources_uniform(x, v, Tb, (sensor.fov_up_rad, sensor.fov_down_rad, H, W, lo, hi), out[b])
        else:
            _sources_beams(x, v, Tb, table_args(sensor), (H, W, lo, hi), out[b])
    return out


def asa_compiled(
    features_prev: torch.Tensor, xyz_prev: torch.Tensor, valid_prev: torch.Tensor, T_prev_to_cur: torch.Tensor,
    sensor: Sensor,
) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """(moved features, hit mask) of `asa.asa` on the CPU; the features keep their gradient when they need one
    (the gather is then torch's), else the gather is compiled too."""
    B, C, H, W = features_prev.shape
    src = torch.from_numpy(asa_sources(xyz_prev, valid_prev, T_prev_to_cur, sensor))
    got = src >= 0
    if features_prev.requires_grad and torch.is_grad_enabled():
        idx = src.clamp(min=0)[:, None, :].expand(B, C, H * W)
        moved = torch.gather(features_prev.reshape(B, C, H * W), 2, idx) * got[:, None, :].to(features_prev.dtype)
    else:
        f = features_prev.detach().reshape(B, C, H * W).contiguous().numpy()
        out = np.empty_like(f)
        for b in range(B):
            _gather(f[b], src[b].numpy(), out[b])
        moved = torch.from_numpy(out)
    return moved.reshape(B, C, H, W), got.reshape(B, H, W)
