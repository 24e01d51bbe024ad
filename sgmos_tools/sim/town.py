"""The static world: a grid of streets (road, raised sidewalks, terrain) with buildings, fences, hedges, poles,
signs, trees and parked cars, drawn from a seed."""

from __future__ import annotations

import itertools

import numpy as np

from .actors import car_shape
from .materials import (
    ALBEDO,
    BUILDING,
    FENCE,
    POLE,
    ROAD,
    SIDEWALK,
    TERRAIN,
    TRAFFIC_SIGN,
    TRUNK,
    VEGETATION,
)
from .meshes import Mesh, MeshBuilder, box, cylinder, ellipsoid, quad
from .trajectories import poses_from

BLOCK = 70.0  # distance between parallel streets
ROAD_LINES = (-140.0, -70.0, 0.0, 70.0, 140.0, 210.0)  # street centrelines, in x and in y
ROAD_HALF = 5.5  # two 3.5 m lanes and a 2 m parking strip each side of the centreline
SIDEWALK_W = 3.0
CURB = 0.15  # sidewalk height above the road
TERRAIN_TOP = 0.2
LANE_OFFSET = 1.75  # lane centre from the street centreline
PARKING_OFFSET = 4.5
SIDEWALK_OFFSET = ROAD_HALF + SIDEWALK_W / 2.0


def build_town(rng: np.random.Generator, next_instance: list[int]) -> tuple[Mesh, list[int]]:
    """The static mesh and the instance ids of its parked cars (``next_instance`` is a shared counter)."""
    b = MeshBuilder()
    lo, hi = ROAD_LINES[0] - ROAD_HALF, ROAD_LINES[-1] + ROAD_HALF
    b.add(*quad(lo, lo, hi, hi, 0.0), ROAD, ALBEDO[ROAD])
    # open terrain beyond the town so that far rays still find ground
    far = 400.0
    for x0, y0, x1, y1 in ((-far, -far, far, lo), (-far, hi, far, far), (-far, lo, lo, hi), (hi, lo, far, hi)):
        b.add(*quad(x0, y0, x1, y1, 0.0), TERRAIN, ALBEDO[TERRAIN])
    parked: list[int] = []
    for xa, xb in itertools.pairwise(ROAD_LINES):
        for ya, yb in itertools.pairwise(ROAD_LINES):
            _block(b, rng, xa, xb, ya, yb, parked, next_instance)
    return b.build(), parked


def _block(
    b: MeshBuilder,
    rng: np.random.Generator,
    xa: float,
    xb: float,
    ya: float,
    yb: float,
    parked: list[int],
    next_instance: list[int],
) -> None:
    sx0, sx1, sy0, sy1 = xa + ROAD_HALF, xb - ROAD_HALF, ya + ROAD_HALF, yb - ROAD_HALF
    cx, cy = (sx0 + sx1) / 2, (sy0 + sy1) / 2
    b.add(*box((cx, cy, (CURB - 0.3) / 2), (sx1 - sx0, sy1 - sy0, CURB + 0.3)), SIDEWALK, ALBEDO[SIDEWALK])
    tx0, tx1, ty0, ty1 = sx0 + SIDEWALK_W, sx1 - SIDEWALK_W, sy0 + SIDEWALK_W, sy1 - SIDEWALK_W
    b.add(*box((cx, cy, (TERRAIN_TOP - 0.3) / 2), (tx1 - tx0, ty1 - ty0, TERRAIN_TOP + 0.3)), TERRAIN, ALBEDO[TERRAIN])
    # each edge: (start xy, unit direction along it, inward normal, length), walking counter-clockwise
    edges = (
        ((tx0, ty0), (1.0, 0.0), (0.0, 1.0), tx1 - tx0),
        ((tx1, ty0), (0.0, 1.0), (-1.0, 0.0), ty1 - ty0),
        ((tx1, ty1), (-1.0, 0.0), (0.0, -1.0), tx1 - tx0),
        ((tx0, ty1), (0.0, -1.0), (1.0, 0.0), ty1 - ty0),
    )
    for k, (p0_xy, u_xy, n_xy, length) in enumerate(edges):
        p0, u, n = np.asarray(p0_xy), np.asarray(u_xy), np.asarray(n_xy)
        margin = 2.0 if k % 2 == 0 else 18.0  # side edges leave the corners to the front and back rows
        _frontage(b, rng, p0, u, n, length, margin)
        _trees(b, rng, p0, u, n, length)
        _poles(b, rng, p0 - n * (SIDEWALK_W - 0.45), u, n, length)
        _parked_cars(b, rng, p0 - n * (SIDEWALK_W + ROAD_HALF - PARKING_OFFSET), u, length, parked, next_instance)


def _frontage(b, rng, p0, u, n, length, margin) -> None:
    """Buildings set back from the terrain edge, with fences or hedges in the gaps."""
    yaw = float(np.arctan2(u[1], u[0]))
    pos = margin
    while pos < length - margin - 6.0:
        w = min(rng.uniform(10.0, 24.0), length - margin - pos)
        if rng.random() < 0.75:
            depth, height, setback = rng.uniform(8.0, 16.0), rng.uniform(5.0, 18.0), rng.uniform(2.5, 6.0)
            c = p0 + u * (pos + w / 2) + n * (setback + depth / 2)
            albedo = ALBEDO[BUILDING] * rng.uniform(0.6, 1.4)
            b.add(*box((c[0], c[1], height / 2), (w, depth, height), yaw), BUILDING, albedo)
        elif rng.random() < 0.6:
            c = p0 + u * (pos + w / 2) + n * 0.6
            h = rng.uniform(1.0, 1.9)
            b.add(*box((c[0], c[1], TERRAIN_TOP + h / 2), (w, 0.06, h), yaw), FENCE, ALBEDO[FENCE])
        else:
            c = p0 + u * (pos + w / 2) + n * 1.0
            h = rng.uniform(0.9, 1.6)
            b.add(*box((c[0], c[1], TERRAIN_TOP + h / 2), (w, 0.9, h), yaw), VEGETATION, ALBEDO[VEGETATION])
        pos += w + rng.uniform(2.0, 8.0)


def _trees(b, rng, p0, u, n, length) -> None:
    pos = rng.uniform(3.0, 10.0)
    while pos < length - 3.0:
        if rng.random() < 0.6:
            c = p0 + u * pos + n * rng.uniform(0.9, 1.6)
            r, h, rc = rng.uniform(0.12, 0.3), rng.uniform(1.8, 3.0), rng.uniform(1.2, 2.6)
            b.add(*cylinder(c[0], c[1], 0.0, TERRAIN_TOP + h + 0.3 * rc, r), TRUNK, ALBEDO[TRUNK])
            crown = (c[0], c[1], TERRAIN_TOP + h + rc)
            b.add(*ellipsoid(crown, (rc, rc, rc * 1.2)), VEGETATION, ALBEDO[VEGETATION] * rng.uniform(0.8, 1.2))
        pos += rng.uniform(7.0, 15.0)


def _poles(b, rng, p0, u, n, length) -> None:
    """Street lights and sign posts along the curb."""
    yaw = float(np.arctan2(u[1], u[0]))
    pos = rng.uniform(4.0, 12.0)
    while pos < length - 4.0:
        c = p0 + u * pos
        h = rng.uniform(3.0, 8.0)
        b.add(*cylinder(c[0], c[1], 0.0, h, rng.uniform(0.07, 0.13), 6), POLE, ALBEDO[POLE])
        if rng.random() < 0.35:
            s = c - n * 0.08
            b.add(*box((s[0], s[1], h - 0.4), (0.65, 0.04, 0.65), yaw), TRAFFIC_SIGN, ALBEDO[TRAFFIC_SIGN])
        pos += rng.uniform(16.0, 30.0)


def _parked_cars(b, rng, p0, u, length, parked, next_instance) -> None:
    """Parked cars on the parking strip: a movable class, static for the whole sequence."""
    pos = 4.0  # keep clear of the intersections
    yaw = float(np.arctan2(u[1], u[0]))
    while pos < length - 4.0:
        if rng.random() < 0.45:
            inst = next_instance[0]
            next_instance[0] += 1
            heading = yaw + (np.pi if rng.random() < 0.5 else 0.0) + rng.normal(0.0, 0.03)
            c = p0 + u * pos
            shape = car_shape(rng, inst).transformed(poses_from(c, np.asarray([heading]), 0.0)[0])
            b.add_mesh(shape)
            parked.append(inst)
        pos += rng.uniform(6.2, 7.5)
