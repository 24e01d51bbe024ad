"""Surface normals from a range image: the cross product of neighbouring pixels' offsets (numba, with the numpy
form kept as its reference)."""

from __future__ import annotations

import math

import numpy as np

from ..native.jit import numba


def _neighbour(a: np.ndarray, drow: int, dcol: int) -> np.ndarray:
    """a shifted so that out[r, c] = a[r + drow, c + dcol]; columns wrap (360 degrees), rows pad with NaN."""
    out = np.roll(a, -dcol, axis=-1)
    if drow:
        out = np.roll(out, -drow, axis=-2)
        if drow > 0:
            out[..., -drow:, :] = np.nan
        else:
            out[..., :-drow, :] = np.nan
    return out


def range_image_normals_numpy(image: np.ndarray, *, max_jump: float = 0.1, min_jump: float = 0.3) -> np.ndarray:
    """(H, W, 3) float32 unit normals in the scan frame, NaN where no two fitting neighbours exist.

    Neighbours whose range differs from the pixel's by more than ``min_jump + max_jump * r`` belong to another
    surface and are not used; the normal uses the nearer fitting neighbour on each axis.
    """
    rng = np.where(image[0] > 0, image[0], np.nan).astype(np.float64)
    xyz = np.where(image[0] > 0, image[1:4], np.nan).astype(np.float64)
    lim = min_jump + max_jump * rng

    def axis_offset(d_a: tuple[int, int], d_b: tuple[int, int]) -> np.ndarray:
        best = np.full(xyz.shape, np.nan)
        best_gap = np.full(rng.shape, np.inf)
        for d in (d_a, d_b):
            gap = np.abs(_neighbour(rng, *d) - rng)
            ok = gap <= lim
            off = _neighbour(xyz, *d) - xyz
            if d == d_b:
                off = -off  # keep a consistent orientation along the axis
            take = ok & (gap < best_gap)
            best[:, take] = off[:, take]
            best_gap = np.where(take, gap, best_gap)
        return best

    du = axis_offset((0, 1), (0, -1))
    dv = axis_offset((1, 0), (-1, 0))
    n = np.cross(du, dv, axis=0)
    norm = np.linalg.norm(n, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    n[:, ~(norm > 1e-9)] = np.nan
    return np.moveaxis(n, 0, -1).astype(np.float32)


@numba.njit(cache=True, nogil=True, inline="always")
def _axis_offset(
    image: np.ndarray, r: int, c: int, da: int, ca: int, rng: float, lim: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """`range_image_normals_numpy`'s axis_offset at one pixel: the offset to the nearer fitting neighbour of
    (r + da, c + ca) and (r - da, c - ca) (the second negated), NaN when neither fits."""
    H, W = image.shape[1], image.shape[2]
    best_gap = np.inf
    out[0] = out[1] = out[2] = np.nan
    for sign in (1, -1):
        rr, cc = r + sign * da, (c + sign * ca) % W
        if rr < 0 or rr >= H or not image[0, rr, cc] > 0:
            continue
        gap = abs(float(image[0, rr, cc]) - rng)
        if gap <= lim and gap < best_gap:
            for k in range(3):
                off = float(image[1 + k, rr, cc]) - float(image[1 + k, r, c])
                out[k] = off if sign == 1 else -off
            best_gap = gap


@numba.njit(cache=True, nogil=True)
def _normals_kernel(image: np.ndarray, max_jump: float, min_jump: float) -> np.ndarray:  # pragma: no cover
    H, W = image.shape[1], image.shape[2]
    out = np.full((H, W, 3), np.nan, dtype=np.float32)
    du = np.empty(3)
    dv = np.empty(3)
    for r in range(H):
        for c in range(W):
            if not image[0, r, c] > 0:
                continue
            rng = float(image[0, r, c])
            lim = min_jump + max_jump * rng
            _axis_offset(image, r, c, 0, 1, rng, lim, du)
            _axis_offset(image, r, c, 1, 0, rng, lim, dv)
            n0 = du[1] * dv[2] - du[2] * dv[1]
            n1 = du[2] * dv[0] - du[0] * dv[2]
            n2 = du[0] * dv[1] - du[1] * dv[0]
            norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            if norm > 1e-9:
                out[r, c, 0], out[r, c, 1], out[r, c, 2] = n0 / norm, n1 / norm, n2 / norm
    return out


def range_image_normals(image: np.ndarray, *, max_jump: float = 0.1, min_jump: float = 0.3) -> np.ndarray:
    """(H, W, 3) float32 unit normals in the scan frame, NaN where no two fitting neighbours exist.

    Neighbours whose range differs from the pixel's by more than ``min_jump + max_jump * r`` belong to another
    surface and are not used; the normal uses the nearer fitting neighbour on each axis. Compiled; tested equal
    to `range_image_normals_numpy`.
    """
    img = np.ascontiguousarray(image, dtype=np.float32)
    return _normals_kernel(img, float(max_jump), float(min_jump))


@numba.njit(cache=True, nogil=True)
def _point_geometry_kernel(
    xyz: np.ndarray, row: np.ndarray, col: np.ndarray, normal_img: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    n = xyz.shape[0]
    r = np.empty(n)
    normals = np.full((n, 3), np.nan, dtype=np.float32)
    for i in range(n):
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        r[i] = math.sqrt(x * x + y * y + z * z)
        if row[i] >= 0:
            normals[i, 0] = normal_img[row[i], col[i], 0]
            normals[i, 1] = normal_img[row[i], col[i], 1]
            normals[i, 2] = normal_img[row[i], col[i], 2]
    return r, normals


def point_geometry(
    xyz: np.ndarray, row: np.ndarray, col: np.ndarray, normal_img: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(range (N,) float64, normal (N, 3) float32) of each point: its pixel's normal, NaN off the image (row < 0).
    One compiled pass for what numpy did in five (norm, full, two masks, a fancy gather: 25 ms a 64 x 2048 scan);
    the range is sqrt((x^2 + y^2) + z^2), numpy's norm of a row to the last bit."""
    from ..native.guards import native_array

    pts = native_array(xyz, "detector points", dtype=np.float64, shape=(None, 3))
    n = pts.shape[0]
    img = native_array(normal_img, "normal image", dtype=np.float32, shape=(None, None, 3))
    rows = native_array(row, "pixel rows", dtype=np.int32, shape=(n,))
    cols = native_array(col, "pixel columns", dtype=np.int32, shape=(n,))
    # the kernel indexes the image by each pixel without bounds checks
    on = rows >= 0
    if on.any() and (rows[on].max() >= img.shape[0] or cols[on].min() < 0 or cols[on].max() >= img.shape[1]):
        raise ValueError("point_geometry: a pixel lies outside the normal image")
    return _point_geometry_kernel(pts, rows, cols, img)
