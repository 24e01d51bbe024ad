"""A ray-cast LiDAR world with moving objects and exact ground truth (``sgmos-tools simulate``).

from sgmos_tools.sim import build_scene, Simulator, make_sequence
sim = Simulator(build_scene(seed=0), "hdl64")
points, labels, pose = sim.render(10)            # (N, 4) float32, (N,) uint32, (4, 4) float64
make_sequence("out/sim", frames=20, sensor="hdl64-512", seed=0)   # a small SemanticKITTI sequence
"""

from __future__ import annotations

from .lidar import Frame, Noise, Simulator
from .scene import Scene, build_scene
from .writer import make_sequence, write_sequence

__all__ = ["Frame", "Noise", "Scene", "Simulator", "build_scene", "make_sequence", "write_sequence"]
