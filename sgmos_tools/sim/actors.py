"""Actors that can move (cars, cyclists, pedestrians): their low-poly shapes and per-scan ground-truth class."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .materials import ALBEDO, BICYCLIST, CAR, MOVING_TWIN, PERSON
from .meshes import Mesh, MeshBuilder, box, ellipsoid
from .trajectories import Trajectory


@dataclass
class Actor:
    """A movable object: class, instance id, shape in its own frame (x forward, origin on the ground) and path.

    ``kind`` is 'car', 'cyclist' or 'pedestrian'; ``motion`` says how it was scripted (e.g. 'follow', 'oncoming',
    'stop-and-go', 'slow', 'crossing', 'standing') for documentation and tests.
    """

    kind: str
    semantic: int
    instance: int
    shape: Mesh
    trajectory: Trajectory
    motion: str = "straight"

    def pose(self, t: float) -> np.ndarray:
        return self.trajectory.pose(t)

    def moving(self, t: float) -> bool:
        return self.trajectory.moving(t)

    def semantic_at(self, t: float) -> int:
        """The raw SemanticKITTI class at time t: the moving twin (252, 253, 254) while it moves."""
        return MOVING_TWIN[self.semantic] if self.moving(t) else self.semantic

    @property
    def radius(self) -> float:
        """Radius of a vertical cylinder about the origin holding the shape (for culling)."""
        return float(np.linalg.norm(self.shape.vertices[:, :2], axis=1).max())


def car_shape(rng: np.random.Generator, instance: int = 0, actor: int = -1) -> Mesh:
    """A car: body, cabin and four wheels (3.9-4.8 m long)."""
    L, W, H = rng.uniform(3.9, 4.8), rng.uniform(1.72, 1.9), rng.uniform(1.4, 1.6)
    albedo = float(np.clip(ALBEDO[CAR] * rng.uniform(0.35, 1.6), 0.05, 0.95))
    b = MeshBuilder()
    b.add(*box((0.0, 0.0, 0.7), (L, W, 0.7)), CAR, albedo, instance, actor)
    b.add(*box((-0.08 * L, 0.0, 0.5 * (1.05 + H)), (0.5 * L, 0.92 * W, H - 1.05)), CAR, albedo * 0.6, instance, actor)
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add(*box((sx * 0.33 * L, sy * 0.42 * W, 0.32), (0.62, 0.22, 0.64)), CAR, 0.1, instance, actor)
    return b.build()


def cyclist_shape(rng: np.random.Generator, instance: int = 0, actor: int = -1) -> Mesh:
    """A bicycle with its rider (both labelled bicyclist, as in SemanticKITTI)."""
    a = ALBEDO[BICYCLIST] * rng.uniform(0.7, 1.3)
    b = MeshBuilder()
    for x in (-0.52, 0.52):
        b.add(*box((x, 0.0, 0.34), (0.66, 0.06, 0.66)), BICYCLIST, 0.15, instance, actor)
    b.add(*box((0.0, 0.0, 0.72), (1.0, 0.08, 0.12)), BICYCLIST, a, instance, actor)
    b.add(*box((-0.12, 0.0, 0.85), (0.25, 0.32, 0.5)), BICYCLIST, a, instance, actor)
    b.add(*box((0.0, 0.0, 1.32), (0.42, 0.4, 0.6)), BICYCLIST, a, instance, actor)
    b.add(*ellipsoid((0.12, 0.0, 1.75), (0.12, 0.1, 0.13)), BICYCLIST, a, instance, actor)
    return b.build()


def pedestrian_shape(rng: np.random.Generator, instance: int = 0, actor: int = -1) -> Mesh:
    """A person 1.55-1.9 m tall: legs, torso, arms, head."""
    h = rng.uniform(1.55, 1.9)
    a = ALBEDO[PERSON] * rng.uniform(0.6, 1.5)
    b = MeshBuilder()
    for y in (-0.1, 0.1):
        b.add(*box((0.0, y, 0.24 * h), (0.18, 0.15, 0.47 * h)), PERSON, a * 0.8, instance, actor)
    b.add(*box((0.0, 0.0, 0.645 * h), (0.26, 0.42, 0.35 * h)), PERSON, a, instance, actor)
    for y in (-0.26, 0.26):
        b.add(*box((0.0, y, 0.62 * h), (0.1, 0.09, 0.32 * h)), PERSON, a, instance, actor)
    b.add(*ellipsoid((0.0, 0.0, 0.9 * h), (0.1, 0.09, 0.12)), PERSON, a, instance, actor)
    return b.build()


SHAPES = {"car": (CAR, car_shape), "cyclist": (BICYCLIST, cyclist_shape), "pedestrian": (PERSON, pedestrian_shape)}
