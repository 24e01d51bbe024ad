"""The signed visibility test of one scan's points against another scan's range image (numba, CPU).

For each point p of the target scan, moved into the query scan's frame, the query's ranges in a window around p's
pixel decide FREE (the query beam passed clearly beyond p), HIT (a return within tau of p) or NONE (occluded, no
return, outside the field of view, too near, too grazing): absence of evidence is never motion.
"""

from __future__ import annotations

import math
import types

import numba
import numpy as np

from ..native_guards import native_array
from ..projection.spherical import make_spherical_pixel, scalar_ops
from ..sensors import Sensor

NONE, FREE, HIT = 0, 1, 2

# The projection's one formula, compiled for scalars exactly as the projection's numba backend does.
_ops = tuple(numba.njit(cache=True)(f) if isinstance(f, types.FunctionType) else f for f in scalar_ops())
_pixel = numba.njit(cache=True)(make_spherical_pixel(*_ops))


def extended_fov(sensor: Sensor) -> tuple[float, float, int]:
    """Field of view grown by one row on each side (radians) and its row count.

    Projecting with it, rows 0 and H+1 collect every point above or below the sensor's field (the formula clamps),
    so ``row - 1`` outside [0, H) means "not seen by this sensor" without a second copy of the maths.
    """
    d = sensor.fov_rad / sensor.H
    return sensor.fov_up_rad + d, sensor.fov_down_rad - d, sensor.H + 2


@numba.njit(cache=True, nogil=True, inline="always")
def _point_state(
    x: float,
    y: float,
    z: float,
    nx: float,
    ny: float,
    nz: float,
    T: np.ndarray,
    ox: float,
    oy: float,
    oz: float,
    ranges: np.ndarray,
    fov_up_ext: float,
    fov_down_ext: float,
    max_range: float,
    half_rows: int,
    half_cols: int,
    tau0: float,
    tau_rel: float,
    beam: float,
    max_tan: float,
    default_tan: float,
    ego: float,
    min_cos_view: float,
    lateral_margin: float,
) -> int:  # pragma: no cover - compiled
    """NONE / FREE / HIT of one target point (target frame) against query ranges; T: query <- target, o: the
    query origin in the target frame. The one definition of the test, shared by both kernels below."""
    H, W = ranges.shape
    qx = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
    qy = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
    qz = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
    r, v, u, valid = _pixel(qx, qy, qz, fov_up_ext, fov_down_ext, H + 2, W, 0.0, max_range)
    row = int(v) - 1
    col = int(u)
    if not valid or r < ego or row < 0 or row >= H:
        return 0
    # incidence of the query ray on the target's surface
    tan_inc = default_tan
    if not math.isnan(nx):
        c = abs(nx * (x - ox) + ny * (y - oy) + nz * (z - oz)) / r
        c = min(c, 1.0)
        tan_inc = math.sqrt(max(1.0 - c * c, 0.0)) / max(c, 1e-6)
    grazing = tan_inc > max_tan
    tau = tau0 + tau_rel * r + r * beam * min(tan_inc, max_tan)
    # the centre pixel first: most static points hit there, and any hit decides
    rq = ranges[row, col]
    if rq >= ego and abs(rq - r) <= tau:
        return 2
    invalid = False
    mn = np.inf
    for dr in range(-half_rows, half_rows + 1):
        rr = row + dr
        if rr < 0 or rr >= H:
            invalid = True
            continue
        for dc in range(-half_cols, half_cols + 1):
            cc = col + dc  # columns wrap (360 degrees); |dc| < W, so no division is needed
            if cc < 0:
                cc += W
            elif cc >= W:
                cc -= W
            rq = ranges[rr, cc]
            if rq < ego:  # no return (-1) or an ego return: no evidence from this pixel
                invalid = True
                continue
            if abs(rq - r) <= tau:
                return 2
            mn = min(mn, rq)
    # seen from a direction turned far from the target's, a surface point of a small object (a pole) sits on its
    # silhouette and the query ray passes just beside it: a return within tau of r up to lateral_margin metres
    # aside then counts as HIT (issue 10); views from nearly the same direction keep the plain window
    if lateral_margin > 0.0:
        rt = math.sqrt(x * x + y * y + z * z)
        cos_view = (x * (x - ox) + y * (y - oy) + z * (z - oz)) / max(rt * r, 1e-12)
        if cos_view < min_cos_view:
            wide = min(math.ceil(math.atan2(lateral_margin, r) * W / (2.0 * math.pi)), W // 8)
            for dc in range(-wide, wide + 1):
                cc = (col + dc) % W
                for dr in range(-half_rows, half_rows + 1):
                    rr = row + dr
                    if 0 <= rr < H and ranges[rr, cc] >= ego and abs(ranges[rr, cc] - r) <= tau:
                        return 2
    if not invalid and not grazing and mn > r + tau:
        return 1
    return 0


@numba.njit(cache=True, nogil=True)
def _origin(T: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """The query sensor's origin in the target frame: -R^T t."""
    ox = -(T[0, 0] * T[0, 3] + T[1, 0] * T[1, 3] + T[2, 0] * T[2, 3])
    oy = -(T[0, 1] * T[0, 3] + T[1, 1] * T[1, 3] + T[2, 1] * T[2, 3])
    oz = -(T[0, 2] * T[0, 3] + T[1, 2] * T[1, 3] + T[2, 2] * T[2, 3])
    return ox, oy, oz


@numba.njit(cache=True, nogil=True)
def visibility_kernel(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    T: np.ndarray,
    ranges: np.ndarray,
    fov_up_ext: float,
    fov_down_ext: float,
    max_range: float,
    half_rows: int,
    half_cols: int,
    tau0: float,
    tau_rel: float,
    beam: float,
    max_tan: float,
    default_tan: float,
    ego: float,
    min_cos_view: float,
    lateral_margin: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Classify every active point (xyz, target frame) against query ranges (H, W); T: query <- target."""
    ox, oy, oz = _origin(T)
    for i in range(xyz.shape[0]):
        out[i] = 0
        if active[i]:
            out[i] = _point_state(xyz[i, 0], xyz[i, 1], xyz[i, 2], normals[i, 0], normals[i, 1], normals[i, 2], T,
                                  ox, oy, oz, ranges, fov_up_ext, fov_down_ext, max_range, half_rows, half_cols,
                                  tau0, tau_rel, beam, max_tan, default_tan, ego, min_cos_view,
                                  lateral_margin)  # fmt: skip


@numba.njit(cache=True, nogil=True, parallel=True)
def visibility_counts_kernel(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    Ts: np.ndarray,
    ranges: np.ndarray,
    band_of: np.ndarray,
    fov_up_ext: float,
    fov_down_ext: float,
    max_range: float,
    half_rows: int,
    half_cols: int,
    tau0: float,
    tau_rel: float,
    beam: float,
    max_tan: float,
    default_tan: float,
    ego: float,
    min_cos_view: float,
    lateral_margin: float,
    n_free: np.ndarray,
    n_hit: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """FREE / HIT counts of every active point against K query scans (Ts (K, 4, 4), ranges (K, H, W)).

    n_free / n_hit (B, N): band b counts the scans k with band_of[k] >= b (band_of: how many vote bands the scan's
    offset reaches). Points run in parallel; each writes only its own counts, so the result is thread-count free.
    """
    K = Ts.shape[0]
    B = n_free.shape[0]
    origins = np.empty((K, 3))
    for k in range(K):
        ox, oy, oz = _origin(Ts[k])
        origins[k, 0], origins[k, 1], origins[k, 2] = ox, oy, oz
    N = xyz.shape[0]
    block = 2048  # points per parallel block: one query image at a time stays in cache for the block
    for blk in numba.prange((N + block - 1) // block):
        lo = blk * block
        hi = min(lo + block, N)
        for i in range(lo, hi):
            for b in range(B):
                n_free[b, i] = 0
                n_hit[b, i] = 0
        for k in range(K):
            T = Ts[k]
            img = ranges[k]
            ox, oy, oz = origins[k, 0], origins[k, 1], origins[k, 2]
            nb = band_of[k]
            for i in range(lo, hi):
                if not active[i]:
                    continue
                st = _point_state(xyz[i, 0], xyz[i, 1], xyz[i, 2], normals[i, 0], normals[i, 1], normals[i, 2],
                                  T, ox, oy, oz, img, fov_up_ext, fov_down_ext, max_range, half_rows, half_cols,
                                  tau0, tau_rel, beam, max_tan, default_tan, ego, min_cos_view,
                                  lateral_margin)  # fmt: skip
                if st == 1:
                    for b in range(nb):
                        n_free[b, i] += 1
                elif st == 2:
                    for b in range(nb):
                        n_hit[b, i] += 1


def _kernel_args(sensor: Sensor, beam_scale: float, max_incidence: float, default_incidence: float) -> tuple:
    """The sensor- and parameter-derived scalars both kernels take."""
    up, down, _ = extended_fov(sensor)
    beam = beam_scale * max(sensor.fov_rad / sensor.H, 2.0 * math.pi / sensor.W)
    return (
        up,
        down,
        float(sensor.max_range),
        beam,
        math.tan(math.radians(max_incidence)),
        math.tan(math.radians(default_incidence)),
    )


def classify(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    T_query_target: np.ndarray,
    query_ranges: np.ndarray,
    sensor: Sensor,
    *,
    half_rows: int,
    half_cols: int,
    tau0: float,
    tau_rel: float,
    beam_scale: float,
    max_incidence: float,
    default_incidence: float,
    ego_range: float,
    max_view_change: float = 180.0,
    lateral_margin: float = 0.0,
) -> np.ndarray:
    """(N,) int8 NONE / FREE / HIT of target points against one query range image.

    ``max_view_change`` (degrees), ``lateral_margin`` (metres): a query that sees the point from a direction
    turned further than max_view_change from the target scan's counts a return within tau up to lateral_margin
    aside as HIT.
    """
    up, down, max_range, beam, max_tan, default_tan = _kernel_args(sensor, beam_scale, max_incidence, default_incidence)
    # the kernel indexes the query image by the sensor's pixel of each point, without bounds checks
    xyz = native_array(xyz, "visibility points", dtype=np.float64, shape=(None, 3))
    normals = native_array(normals, "visibility normals", dtype=np.float32, shape=(xyz.shape[0], 3))
    active = native_array(active, "visibility mask", dtype=np.bool_, shape=(xyz.shape[0],))
    T = native_array(T_query_target, "visibility pose", dtype=np.float64, shape=(4, 4), finite=True)
    ranges = native_array(query_ranges, "visibility range image", dtype=np.float32, shape=(sensor.H, sensor.W))
    out = np.zeros(xyz.shape[0], dtype=np.int8)
    visibility_kernel(
        xyz,
        normals,
        active,
        T,
        ranges,
        up,
        down,
        max_range,
        int(half_rows),
        int(half_cols),
        float(tau0),
        float(tau_rel),
        beam,
        max_tan,
        default_tan,
        float(ego_range),
        math.cos(math.radians(min(max_view_change, 180.0))),
        float(lateral_margin),
        out,
    )
    return out


def count_states(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    Ts: np.ndarray,
    query_ranges: np.ndarray,
    band_of: np.ndarray,
    n_bands: int,
    sensor: Sensor,
    *,
    half_rows: int,
    half_cols: int,
    tau0: float,
    tau_rel: float,
    beam_scale: float,
    max_incidence: float,
    default_incidence: float,
    ego_range: float,
    max_view_change: float = 180.0,
    lateral_margin: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(n_free, n_hit), each (n_bands, N) int16: `classify` against K query scans at once, counted per vote band
    (scan k counts in bands 0 .. band_of[k]-1), without the (K, N) states in between; both cores used."""
    up, down, max_range, beam, max_tan, default_tan = _kernel_args(sensor, beam_scale, max_incidence, default_incidence)
    n = xyz.shape[0]
    n_free = np.zeros((n_bands, n), dtype=np.int16)
    n_hit = np.zeros((n_bands, n), dtype=np.int16)
    if len(Ts) == 0:
        return n_free, n_hit
    # the kernel indexes the query images by the sensor's pixel of each point, without bounds checks
    xyz = native_array(xyz, "visibility points", dtype=np.float64, shape=(None, 3))
    K = len(Ts)
    visibility_counts_kernel(
        xyz,
        native_array(normals, "visibility normals", dtype=np.float32, shape=(n, 3)),
        native_array(active, "visibility mask", dtype=np.bool_, shape=(n,)),
        native_array(Ts, "visibility poses", dtype=np.float64, shape=(K, 4, 4), finite=True),
        native_array(query_ranges, "visibility range images", dtype=np.float32, shape=(K, sensor.H, sensor.W)),
        native_array(band_of, "vote bands", dtype=np.int64, shape=(K,)),
        up,
        down,
        max_range,
        int(half_rows),
        int(half_cols),
        float(tau0),
        float(tau_rel),
        beam,
        max_tan,
        default_tan,
        float(ego_range),
        math.cos(math.radians(min(max_view_change, 180.0))),
        float(lateral_margin),
        n_free,
        n_hit,
    )
    return n_free, n_hit
