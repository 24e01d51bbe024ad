"""Triangle-mesh primitives for the simulated world, with per-triangle ground-truth attributes.

Every triangle carries a raw SemanticKITTI semantic id, an instance id, an albedo (for intensities) and the index of
the actor it belongs to (-1 for the static world), so a ray hit's label is a lookup by primitive id.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Mesh:
    """Vertices (V, 3) float64 and triangles (T, 3) int64 with per-triangle semantic, instance, albedo, actor."""

    vertices: np.ndarray
    triangles: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    albedo: np.ndarray
    actor: np.ndarray

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def transformed(self, T: np.ndarray) -> Mesh:
        """The mesh moved by a 4x4 rigid transform (attributes shared)."""
        v = self.vertices @ T[:3, :3].T + T[:3, 3]
        return Mesh(v, self.triangles, self.semantic, self.instance, self.albedo, self.actor)


def empty_mesh() -> Mesh:
    return Mesh(
        np.zeros((0, 3)),
        np.zeros((0, 3), dtype=np.int64),
        np.zeros(0, dtype=np.uint16),
        np.zeros(0, dtype=np.uint32),
        np.zeros(0, dtype=np.float32),
        np.zeros(0, dtype=np.int32),
    )


def concat(meshes: list[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` (triangle order kept, so attributes stay aligned)."""
    meshes = [m for m in meshes if m.n_triangles]
    if not meshes:
        return empty_mesh()
    offsets = np.cumsum([0] + [m.vertices.shape[0] for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.triangles + o for m, o in zip(meshes, offsets, strict=True)]),
        np.concatenate([m.semantic for m in meshes]),
        np.concatenate([m.instance for m in meshes]),
        np.concatenate([m.albedo for m in meshes]),
        np.concatenate([m.actor for m in meshes]),
    )


class MeshBuilder:
    """Collects primitives (each with its semantic id, instance id and albedo) into one :class:`Mesh`."""

    def __init__(self) -> None:
        self._parts: list[Mesh] = []

    def add(
        self,
        vertices: np.ndarray,
        triangles: np.ndarray,
        semantic: int,
        albedo: float,
        instance: int = 0,
        actor: int = -1,
    ) -> None:
        n = triangles.shape[0]
        self._parts.append(
            Mesh(
                np.asarray(vertices, dtype=np.float64),
                np.asarray(triangles, dtype=np.int64),
                np.full(n, semantic, dtype=np.uint16),
                np.full(n, instance, dtype=np.uint32),
                np.full(n, albedo, dtype=np.float32),
                np.full(n, actor, dtype=np.int32),
            )
        )

    def add_mesh(self, mesh: Mesh) -> None:
        """Add a finished mesh, keeping its own per-triangle attributes."""
        self._parts.append(mesh)

    def build(self) -> Mesh:
        return concat(self._parts)


# Box corners (corner k has bits x, y, z) and faces as quads of corner indices, wound outward.
_BOX_CORNERS = np.array([[(k & 1) * 2 - 1, ((k >> 1) & 1) * 2 - 1, ((k >> 2) & 1) * 2 - 1] for k in range(8)], float)
_BOX_QUADS = ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5))
_BOX_TRIS = np.array([t for a, b, c, d in _BOX_QUADS for t in ((a, b, c), (a, c, d))], dtype=np.int64)


def box(
    center: tuple[float, float, float], size: tuple[float, float, float], yaw: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """An oriented box: (vertices (8, 3), triangles (12, 3)); ``center`` is the box centre."""
    corners = _BOX_CORNERS * (np.asarray(size, dtype=np.float64) / 2.0)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return corners @ rot.T + np.asarray(center, dtype=np.float64), _BOX_TRIS.copy()


def cylinder(
    x: float, y: float, z0: float, z1: float, radius: float, segments: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """A vertical closed cylinder (prism with ``segments`` sides)."""
    ang = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    ring = np.stack([x + radius * np.cos(ang), y + radius * np.sin(ang)], axis=1)
    v = np.concatenate(
        [np.column_stack([ring, np.full(segments, z0)]), np.column_stack([ring, np.full(segments, z1)]), [[x, y, z0]]]
    )
    v = np.concatenate([v, [[x, y, z1]]])
    tris = []
    bc, tc = 2 * segments, 2 * segments + 1
    for i in range(segments):
        j = (i + 1) % segments
        tris += [(i, j, segments + j), (i, segments + j, segments + i), (bc, j, i), (tc, segments + i, segments + j)]
    return v, np.asarray(tris, dtype=np.int64)


def _icosphere() -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=np.float64,
    )  # fmt: skip
    f = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
        (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
        (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    # one subdivision: 80 faces, round enough for tree crowns and heads
    verts = [tuple(p) for p in v / np.linalg.norm(v, axis=1, keepdims=True)]
    cache: dict[tuple[int, int], int] = {}

    def mid(a: int, b: int) -> int:
        key = (min(a, b), max(a, b))
        if key not in cache:
            p = (np.asarray(verts[a]) + np.asarray(verts[b])) / 2.0
            verts.append(tuple(p / np.linalg.norm(p)))
            cache[key] = len(verts) - 1
        return cache[key]

    faces = []
    for a, b, c in f:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    return np.asarray(verts), np.asarray(faces, dtype=np.int64)


_SPHERE_V, _SPHERE_F = _icosphere()


def ellipsoid(center: tuple[float, float, float], radii: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """An ellipsoid (subdivided icosahedron, 80 faces)."""
    return _SPHERE_V * np.asarray(radii) + np.asarray(center), _SPHERE_F.copy()


def quad(x0: float, y0: float, x1: float, y1: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    """A horizontal rectangle facing up."""
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)
    return v, np.array([(0, 1, 2), (0, 2, 3)], dtype=np.int64)
