"""Small simulated sequences for the geometric-detector and run tests (the SIM helper's Python API)."""

from __future__ import annotations

from pathlib import Path


def sim_sequence(out: Path, *, seed: int, frames: int, sensor: str = "hdl64-512", fmt: str = "kitti") -> Path:
    """Simulate ``frames`` scans of the seed's town into ``out``; returns ``out/sequences/00`` (``out/sim.mcap``
    is written too with fmt 'both')."""
    from sgmos_tools.sim.writer import make_sequence

    make_sequence(out, frames=frames, sensor=sensor, seed=seed, fmt=fmt)
    return Path(out) / "sequences" / "00"
