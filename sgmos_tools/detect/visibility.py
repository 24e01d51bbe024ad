"""The signed visibility test of one scan's points against another scan's range image (numba, CPU).

For each point p of the target scan, moved into the query scan's frame, the query's ranges in a window around p's
pixel decide FREE (the query beam passed clearly beyond p), HIT (a return within tau of p) or NONE (occluded, no
return, outside the field of view, too near, too grazing): absence of evidence is never motion.

A rolling-shutter query (a deskewed scan) is read as its sensor fired it: its skewed range image, each column with
the pose of that column's firing (``columns``: query-column frame <- target, one per column). A point first finds
its column through the scan's reference pose, then is tested from that column's pose; a deskewed image read as if
cast from one pose has rays at the sweep's seam that never passed where it says (issue 22, part 4).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..geometry.compiled import apply_rigid, rigid_rows
from ..native.guards import native_array
from ..native.jit import numba
from ..projection.numba_fast import fast_uv, floor_uv
from ..projection.numba_fast import pixel_libm as _pixel
from ..sensors.model import Sensor

NONE, FREE, HIT = 0, 1, 2


class VisibilityTest(NamedTuple):
    """The scalars of the test, derived once from the sensor and the parameters (`kernel_constants`); numba passes
    them to the kernels as one value. Angles in radians, distances in metres."""

    fov_up_ext: float  # `extended_fov`
    fov_down_ext: float
    max_range: float
    half_rows: int  # half window
    half_cols: int
    tau0: float
    tau_rel: float
    beam: float  # angular pixel size times beam_scale
    max_tan: float  # tan of max_incidence
    default_tan: float  # tan of default_incidence
    ego: float  # ego_range
    min_cos_view: float  # cos of max_view_change
    lateral_margin: float
    wide_from: float  # query ranges from which the column window is at least one column (inf: never)


def extended_fov(sensor: Sensor) -> tuple[float, float, int]:
    """Field of view grown by one row on each side (radians) and its row count.

    Projecting with it, rows 0 and H+1 collect every point above or below the sensor's field (the formula clamps),
    so ``row - 1`` outside [0, H) means "not seen by this sensor" without a second copy of the maths.
    """
    d = sensor.fov_rad / sensor.H
    return sensor.fov_up_rad + d, sensor.fov_down_rad - d, sensor.H + 2


@numba.njit(cache=True, nogil=True, inline="always")
def _tau(
    x: float,
    y: float,
    z: float,
    nx: float,
    ny: float,
    nz: float,
    ox: float,
    oy: float,
    oz: float,
    r: float,
    c: VisibilityTest,
) -> tuple[float, bool]:  # pragma: no cover - compiled
    """(tau, grazing) of a target point at query range r: the noise band grows with range and with the incidence
    of the query ray on the point's surface (normal n; NaN: none estimated); branch-free, so it vectorises."""
    cos = min(abs(nx * (x - ox) + ny * (y - oy) + nz * (z - oz)) / r, 1.0)
    tan_inc = math.sqrt(max(1.0 - cos * cos, 0.0)) / max(cos, 1e-6)
    tan_inc = c.default_tan if math.isnan(nx) else tan_inc
    return c.tau0 + c.tau_rel * r + r * c.beam * min(tan_inc, c.max_tan), tan_inc > c.max_tan


@numba.njit(cache=True, nogil=True, inline="always")
def _is_hit(rq: float, r: float, tau: float, ego: float) -> bool:  # pragma: no cover - compiled
    """A query return rq answers HIT for a point at range r: a real return (not empty, not the ego vehicle's)
    within tau of it."""
    return (rq >= ego) & (abs(rq - r) <= tau)


@numba.njit(cache=True, nogil=True, inline="always")
def _any_hit(line: np.ndarray, c0: int, c1: int, r: float, tau: float, ego: float) -> bool:  # pragma: no cover
    """Whether any return of line[c0:c1] is a `_is_hit` for range r: one branch-free pass, so it vectorises."""
    found = False
    run = line[c0:c1]  # indexed from 0: no wraparound select
    for c in range(run.shape[0]):
        found |= _is_hit(run[c], r, tau, ego)
    return found


@numba.njit(cache=True, nogil=True, inline="always")
def _state_at(
    x: float,
    y: float,
    z: float,
    ox: float,
    oy: float,
    oz: float,
    r: float,
    row: int,
    col: int,
    tau: float,
    grazing: bool,
    ranges: np.ndarray,
    c: VisibilityTest,
) -> int:  # pragma: no cover - compiled
    """NONE / FREE / HIT of one target point (target frame) whose query range r falls on pixel (row, col) of the
    query ranges, inside the image and beyond the ego range, with its `_tau`; o: the query origin in the target
    frame. The one definition of the test, shared by both kernels below."""
    H, W = ranges.shape
    half_rows, half_cols, ego, lateral_margin = c.half_rows, c.half_cols, c.ego, c.lateral_margin
    if r >= c.wide_from:
        half_cols = max(half_cols, 1)
    # the centre pixel first: most static points hit there, and any hit decides
    if _is_hit(ranges[row, col], r, tau, ego):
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
            if _is_hit(rq, r, tau, ego):
                return 2
            mn = min(mn, rq)
    # seen from a direction turned far from the target's, a surface point of a small object (a pole) sits on its
    # silhouette and the query ray passes just beside it: a return within tau of r up to lateral_margin metres
    # aside then counts as HIT (issue 10); views from nearly the same direction keep the plain window
    if lateral_margin > 0.0:
        rt = math.sqrt(x * x + y * y + z * z)
        cos_view = (x * (x - ox) + y * (y - oy) + z * (z - oz)) / max(rt * r, 1e-12)
        if cos_view < c.min_cos_view:
            wide = min(math.ceil(math.atan2(lateral_margin, r) * W / (2.0 * math.pi)), W // 8)
            # columns col-wide .. col+wide (wrapping once at most, wide <= W // 8) as up to two runs per row
            lo, hi = col - wide, col + wide + 1
            for rr in range(max(row - half_rows, 0), min(row + half_rows + 1, H)):
                line = ranges[rr]
                if _any_hit(line, max(lo, 0), min(hi, W), r, tau, ego) or (
                    lo < 0 and _any_hit(line, lo + W, W, r, tau, ego)) or (
                    hi > W and _any_hit(line, 0, hi - W, r, tau, ego)):  # fmt: skip
                    return 2
    if not invalid and not grazing and mn > r + tau:
        return 1
    return 0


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
    c: VisibilityTest,
) -> int:  # pragma: no cover - compiled
    """`_state_at` of one target point, projected into the query image with libm's angles (the reference
    path); T: query <- target."""
    H, W = ranges.shape
    qx, qy, qz = apply_rigid(x, y, z, rigid_rows(T))
    r, v, u, valid = _pixel(qx, qy, qz, c.fov_up_ext, c.fov_down_ext, H + 2, W, 0.0, c.max_range)
    row = int(v) - 1
    col = int(u)
    if not valid or r < c.ego or row < 0 or row >= H:
        return 0
    tau, grazing = _tau(x, y, z, nx, ny, nz, ox, oy, oz, r, c)
    return _state_at(x, y, z, ox, oy, oz, r, row, col, tau, grazing, ranges, c)


@numba.njit(cache=True, nogil=True)
def _point_state_columns(
    x: float,
    y: float,
    z: float,
    nx: float,
    ny: float,
    nz: float,
    T: np.ndarray,
    columns: np.ndarray,
    origins: np.ndarray,
    ranges: np.ndarray,
    c: VisibilityTest,
) -> int:  # pragma: no cover - compiled
    """`_point_state` against a rolling-shutter query: the column the point falls in through the reference pose T
    picks a firing pose, the column it falls in from there the one it is tested from (``columns[col]``, its origin
    ``origins[col]``): the second step finds the column whose own firing saw the point."""
    H, W = ranges.shape
    col = 0
    for step in range(2):
        qx, qy, qz = apply_rigid(x, y, z, rigid_rows(T if step == 0 else columns[col]))
        _, _, u, valid = _pixel(qx, qy, qz, c.fov_up_ext, c.fov_down_ext, H + 2, W, 0.0, c.max_range)
        if not valid:
            return 0
        col = min(max(int(u), 0), W - 1)
    return _point_state(x, y, z, nx, ny, nz, columns[col], origins[col, 0], origins[col, 1], origins[col, 2],
                        ranges, c)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _column_origins(columns: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """(..., 3) origins in the target frame of (..., 4, 4) query-column <- target poses."""
    flat = columns.reshape(-1, 4, 4)
    out = np.empty((flat.shape[0], 3))
    for i in range(flat.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = _origin(flat[i])
    return out.reshape((*columns.shape[:-2], 3))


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
    columns: np.ndarray,
    rolling: bool,
    c: VisibilityTest,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Classify every active point (xyz, target frame) against query ranges (H, W); T: query <- target;
    ``rolling``: test from the firing poses ``columns`` (W, 4, 4), see the module doc."""
    ox, oy, oz = _origin(T)
    origins = _column_origins(columns)
    for i in range(xyz.shape[0]):
        out[i] = 0
        if not active[i]:
            continue
        x, y, z, nx, ny, nz = xyz[i, 0], xyz[i, 1], xyz[i, 2], normals[i, 0], normals[i, 1], normals[i, 2]
        if rolling:
            out[i] = _point_state_columns(x, y, z, nx, ny, nz, T, columns, origins, ranges, c)
        else:
            out[i] = _point_state(x, y, z, nx, ny, nz, T, ox, oy, oz, ranges, c)


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def visibility_counts_kernel(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    Ts: np.ndarray,
    ranges: np.ndarray,
    columns: np.ndarray,
    rolling: np.ndarray,
    band_of: np.ndarray,
    c: VisibilityTest,
    n_free: np.ndarray,
    n_hit: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """FREE / HIT counts of every active point against K query scans (Ts (K, 4, 4), ranges (K, H, W)); a query
    with ``rolling[k]`` is tested from its firing poses ``columns[k]`` (K, W, 4, 4; see the module doc).

    n_free / n_hit (B, N): band b counts the scans k with band_of[k] >= b (band_of: how many vote bands the scan's
    offset reaches). Points run in parallel; each writes only its own counts, so the result is thread-count free.
    """
    K = Ts.shape[0]
    B = n_free.shape[0]
    H, W = ranges.shape[1], ranges.shape[2]
    ego = c.ego
    origins = np.empty((K, 3))
    for k in range(K):
        ox, oy, oz = _origin(Ts[k])
        origins[k, 0], origins[k, 1], origins[k, 2] = ox, oy, oz
    col_origins = _column_origins(columns)
    N = xyz.shape[0]
    # flat views and slices indexed from 0: a constant stride and a provably non-negative index (no wraparound
    # select) let LLVM vectorise pass 1 below
    flat = xyz.reshape(-1)
    flat_n = normals.reshape(-1)
    block = 2048  # points per parallel block: one query image at a time stays in cache for the block
    for blk in numba.prange((N + block - 1) // block):
        lo = blk * block
        hi = min(lo + block, N)
        n = hi - lo
        rng = np.empty(n)
        rows = np.empty(n, dtype=np.int32)
        cols = np.empty(n, dtype=np.int32)
        taus = np.empty(n)
        grazing = np.empty(n, dtype=np.bool_)
        todo = np.empty(n, dtype=np.int8)
        hits = np.empty(n, dtype=np.int16)
        fired = np.empty((n, 3))  # a rolling query's firing origin of each point's column (target frame)
        sub = flat[3 * lo : 3 * hi]
        sub_n = flat_n[3 * lo : 3 * hi]
        act = active[lo:hi]
        for b in range(B):
            n_free[b, lo:hi] = 0
            n_hit[b, lo:hi] = 0
        for k in range(K):
            m = rigid_rows(Ts[k])
            img = ranges[k]
            flat_img = img.reshape(-1)  # indexed by unsigned pixel numbers below: no negative-index select
            ox, oy, oz = origins[k, 0], origins[k, 1], origins[k, 2]
            roll = rolling[k]
            # pass 1, vectorised: each point's query range, pixel (branch-free angles) and tau; a point within
            # GUARD pixels of a pixel edge is left to libm (todo 2), so every pixel is the reference's
            # (numba_fast.py); todo 1: inside the image, to test
            for j in range(n if roll else 0):  # a rolling query: the column's firing pose, then the same
                x, y, z = sub[3 * j], sub[3 * j + 1], sub[3 * j + 2]
                qx, qy, qz = apply_rigid(x, y, z, m)
                r, v, u, valid = fast_uv(qx, qy, qz, c.fov_up_ext, c.fov_down_ext, H + 2, W, 0.0, c.max_range)
                rr, cc, near = floor_uv(v, u, H + 2, W)
                qx, qy, qz = apply_rigid(x, y, z, rigid_rows(columns[k, cc]))
                r, v, u, valid1 = fast_uv(qx, qy, qz, c.fov_up_ext, c.fov_down_ext, H + 2, W, 0.0, c.max_range)
                rr, cc, near1 = floor_uv(v, u, H + 2, W)
                px, py, pz = col_origins[k, cc, 0], col_origins[k, cc, 1], col_origins[k, cc, 2]
                qx, qy, qz = apply_rigid(x, y, z, rigid_rows(columns[k, cc]))
                r, v, u, valid2 = fast_uv(qx, qy, qz, c.fov_up_ext, c.fov_down_ext, H + 2, W, 0.0, c.max_range)
                rr, cc, near2 = floor_uv(v, u, H + 2, W)
                valid &= valid1
                near |= near1
                rr -= np.int32(1)
                tau, graze = _tau(x, y, z, np.float64(sub_n[3 * j]), np.float64(sub_n[3 * j + 1]),
                                  np.float64(sub_n[3 * j + 2]), px, py, pz, max(r, 1e-12), c)  # fmt: skip
                seen = valid & valid2 & act[j]
                near |= near2
                inside = seen & ~near & (r >= ego) & (rr >= 0) & (rr < H)
                rng[j] = r
                rows[j] = min(max(rr, 0), H - 1)
                cols[j] = cc
                taus[j] = tau
                grazing[j] = graze
                fired[j, 0], fired[j, 1], fired[j, 2] = px, py, pz
                todo[j] = np.int8(2) if seen & near else (np.int8(1) if inside else np.int8(0))
            for j in range(0 if roll else n):
                x, y, z = sub[3 * j], sub[3 * j + 1], sub[3 * j + 2]
                qx, qy, qz = apply_rigid(x, y, z, m)
                r, v, u, valid = fast_uv(qx, qy, qz, c.fov_up_ext, c.fov_down_ext, H + 2, W, 0.0, c.max_range)
                rr, cc, near = floor_uv(v, u, H + 2, W)
                rr -= np.int32(1)  # the extended field's rows 0 and H+1 lie outside the image
                tau, graze = _tau(x, y, z, np.float64(sub_n[3 * j]), np.float64(sub_n[3 * j + 1]),
                                  np.float64(sub_n[3 * j + 2]), ox, oy, oz, max(r, 1e-12), c)  # fmt: skip
                seen = valid & act[j]
                inside = seen & ~near & (r >= ego) & (rr >= 0) & (rr < H)
                rng[j] = r
                rows[j] = min(max(rr, 0), H - 1)
                cols[j] = cc
                taus[j] = tau
                grazing[j] = graze
                todo[j] = np.int8(2) if seen & near else (np.int8(1) if inside else np.int8(0))
            # the centre pixel decides most points: HIT (counted here) or on to pass 2
            for j in range(n):
                pixel = np.uint64(rows[j]) * np.uint64(W) + np.uint64(cols[j])
                hit = (todo[j] == 1) & _is_hit(flat_img[pixel], rng[j], taus[j], ego)
                hits[j] = np.int16(hit)
                todo[j] = todo[j] & ~np.int8(hit)  # a hit happens only at todo 1
            for b in range(band_of[k]):
                nh = n_hit[b, lo:hi]
                for j in range(n):
                    nh[j] += hits[j]
            # pass 2: the rest of the test for the points the centre did not decide
            for j in range(n):
                if todo[j] == 0:
                    continue
                i = lo + j
                x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
                if todo[j] == 2 and roll:  # near a pixel edge: the reference path, libm's pixel and all
                    st = _point_state_columns(x, y, z, normals[i, 0], normals[i, 1], normals[i, 2], Ts[k],
                                              columns[k], col_origins[k], img, c)  # fmt: skip
                elif todo[j] == 2:
                    st = _point_state(x, y, z, normals[i, 0], normals[i, 1], normals[i, 2], Ts[k], ox, oy, oz, img,
                                      c)  # fmt: skip
                elif roll:
                    st = _state_at(x, y, z, fired[j, 0], fired[j, 1], fired[j, 2], rng[j], rows[j], cols[j],
                                   taus[j], grazing[j], img, c)  # fmt: skip
                else:
                    st = _state_at(x, y, z, ox, oy, oz, rng[j], rows[j], cols[j], taus[j], grazing[j], img, c)
                if st == 1:
                    for b in range(band_of[k]):
                        n_free[b, i] += 1
                elif st == 2:
                    for b in range(band_of[k]):
                        n_hit[b, i] += 1


def kernel_constants(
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
    wide_from: float = math.inf,
) -> VisibilityTest:
    """The kernels' `VisibilityTest` from the sensor and the test's parameters (degrees, metres)."""
    up, down, _ = extended_fov(sensor)
    return VisibilityTest(
        up,
        down,
        float(sensor.max_range),
        int(half_rows),
        int(half_cols),
        float(tau0),
        float(tau_rel),
        beam_scale * max(sensor.fov_rad / sensor.H, 2.0 * math.pi / sensor.W),
        math.tan(math.radians(max_incidence)),
        math.tan(math.radians(default_incidence)),
        float(ego_range),
        math.cos(math.radians(min(max_view_change, 180.0))),
        float(lateral_margin),
        float(wide_from),
    )


def classify(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    T_query_target: np.ndarray,
    query_ranges: np.ndarray,
    sensor: Sensor,
    columns: np.ndarray | None = None,
    **test: float,
) -> np.ndarray:
    """(N,) int8 NONE / FREE / HIT of target points against one query range image (``columns``: a rolling-shutter
    query's (W, 4, 4) firing poses, query-column frame <- target, see the module doc); ``test``: the keywords of
    `kernel_constants` (half_rows, half_cols, tau0, tau_rel, beam_scale, max_incidence, default_incidence, ego_range,
    and optionally max_view_change in degrees and lateral_margin in metres: a query that sees the point from a
    direction turned further than max_view_change from the target scan's counts a return within tau up to
    lateral_margin aside as HIT)."""
    c = kernel_constants(sensor, **test)  # type: ignore[arg-type]
    # the kernel indexes the query image by the sensor's pixel of each point, without bounds checks
    xyz = native_array(xyz, "visibility points", dtype=np.float64, shape=(None, 3))
    normals = native_array(normals, "visibility normals", dtype=np.float32, shape=(xyz.shape[0], 3))
    active = native_array(active, "visibility mask", dtype=np.bool_, shape=(xyz.shape[0],))
    T = native_array(T_query_target, "visibility pose", dtype=np.float64, shape=(4, 4), finite=True)
    ranges = native_array(query_ranges, "visibility range image", dtype=np.float32, shape=(sensor.H, sensor.W))
    out = np.zeros(xyz.shape[0], dtype=np.int8)
    cols = _checked_columns(None if columns is None else columns[None], 1, sensor.W)
    visibility_kernel(xyz, normals, active, T, ranges, cols[0], columns is not None, c, out)
    return out


def _checked_columns(columns: np.ndarray | None, K: int, W: int) -> np.ndarray:
    """(K, W, 4, 4) finite firing poses for the kernels, or a (K, 1, 4, 4) placeholder they never read (None)."""
    if columns is None:
        return np.zeros((K, 1, 4, 4))
    return native_array(columns, "visibility column poses", dtype=np.float64, shape=(K, W, 4, 4), finite=True)


def count_states(
    xyz: np.ndarray,
    normals: np.ndarray,
    active: np.ndarray,
    Ts: np.ndarray,
    query_ranges: np.ndarray,
    band_of: np.ndarray,
    n_bands: int,
    sensor: Sensor,
    columns: np.ndarray | None = None,
    rolling: np.ndarray | None = None,
    **test: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(n_free, n_hit), each (n_bands, N) int16: `classify` against K query scans at once, counted per vote band
    (scan k counts in bands 0 .. band_of[k]-1), without the (K, N) states in between; both cores used.
    ``columns`` (K, W, 4, 4) with ``rolling`` (K,) bool: the firing poses of the rolling-shutter queries."""
    c = kernel_constants(sensor, **test)  # type: ignore[arg-type]
    n = xyz.shape[0]
    n_free = np.zeros((n_bands, n), dtype=np.int16)
    n_hit = np.zeros((n_bands, n), dtype=np.int16)
    if len(Ts) == 0:
        return n_free, n_hit
    # the kernel indexes the query images by the sensor's pixel of each point, without bounds checks
    xyz = native_array(xyz, "visibility points", dtype=np.float64, shape=(None, 3))
    K = len(Ts)
    rolls = np.zeros(K, dtype=np.bool_) if columns is None or rolling is None else rolling
    visibility_counts_kernel(
        xyz,
        native_array(normals, "visibility normals", dtype=np.float32, shape=(n, 3)),
        native_array(active, "visibility mask", dtype=np.bool_, shape=(n,)),
        native_array(Ts, "visibility poses", dtype=np.float64, shape=(K, 4, 4), finite=True),
        native_array(query_ranges, "visibility range images", dtype=np.float32, shape=(K, sensor.H, sensor.W)),
        _checked_columns(columns, K, sensor.W),
        native_array(rolls, "rolling queries", dtype=np.bool_, shape=(K,)),
        native_array(band_of, "vote bands", dtype=np.int64, shape=(K,)),
        c,
        n_free,
        n_hit,
    )
    return n_free, n_hit
