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
    H, W = ranges.shape
    # the query sensor's origin in the target frame: -R^T t
    ox = -(T[0, 0] * T[0, 3] + T[1, 0] * T[1, 3] + T[2, 0] * T[2, 3])
    oy = -(T[0, 1] * T[0, 3] + T[1, 1] * T[1, 3] + T[2, 1] * T[2, 3])
    oz = -(T[0, 2] * T[0, 3] + T[1, 2] * T[1, 3] + T[2, 2] * T[2, 3])
    for i in range(xyz.shape[0]):
        out[i] = 0
        if not active[i]:
            continue
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        qx = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
        qy = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
        qz = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
        r, v, u, valid = _pixel(qx, qy, qz, fov_up_ext, fov_down_ext, H + 2, W, 0.0, max_range)
        row = int(v) - 1
        col = int(u)
        if not valid or r < ego or row < 0 or row >= H:
            continue
        # incidence of the query ray on the target's surface
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        tan_inc = default_tan
        if not math.isnan(nx):
            c = abs(nx * (x - ox) + ny * (y - oy) + nz * (z - oz)) / r
            c = min(c, 1.0)
            tan_inc = math.sqrt(max(1.0 - c * c, 0.0)) / max(c, 1e-6)
        grazing = tan_inc > max_tan
        tau = tau0 + tau_rel * r + r * beam * min(tan_inc, max_tan)
        hit = False
        invalid = False
        mn = np.inf
        for dr in range(-half_rows, half_rows + 1):
            rr = row + dr
            if rr < 0 or rr >= H:
                invalid = True
                continue
            for dc in range(-half_cols, half_cols + 1):
                cc = (col + dc) % W
                rq = ranges[rr, cc]
                if rq < ego:  # no return (-1) or an ego return: no evidence from this pixel
                    invalid = True
                    continue
                if abs(rq - r) <= tau:
                    hit = True
                mn = min(mn, rq)
        # seen from a direction turned far from the target's, a surface point of a small object (a pole) sits on
        # its silhouette and the query ray passes just beside it: a return within tau of r up to lateral_margin
        # metres aside then counts as HIT (issue 10); views from nearly the same direction keep the plain window
        if not hit and lateral_margin > 0.0:
            rt = math.sqrt(x * x + y * y + z * z)
            cos_view = (x * (x - ox) + y * (y - oy) + z * (z - oz)) / max(rt * r, 1e-12)
            if cos_view < min_cos_view:
                wide = min(math.ceil(math.atan2(lateral_margin, r) * W / (2.0 * math.pi)), W // 8)
                for dc in range(-wide, wide + 1):
                    cc = (col + dc) % W
                    for dr in range(-half_rows, half_rows + 1):
                        rr = row + dr
                        if 0 <= rr < H and ranges[rr, cc] >= ego and abs(ranges[rr, cc] - r) <= tau:
                            hit = True
        if hit:
            out[i] = 2
        elif not invalid and not grazing and mn > r + tau:
            out[i] = 1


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
    up, down, _ = extended_fov(sensor)
    beam = beam_scale * max(sensor.fov_rad / sensor.H, 2.0 * math.pi / sensor.W)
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
        float(sensor.max_range),
        int(half_rows),
        int(half_cols),
        float(tau0),
        float(tau_rel),
        float(beam),
        math.tan(math.radians(max_incidence)),
        math.tan(math.radians(default_incidence)),
        float(ego_range),
        math.cos(math.radians(min(max_view_change, 180.0))),
        float(lateral_margin),
        out,
    )
    return out
