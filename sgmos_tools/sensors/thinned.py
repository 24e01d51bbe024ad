"""A published beam table thinned to every k-th beam (``os1-64-beams-thin4``): a sparser sensor of the same
optics, for training and testing on beam counts no preset has (Ouster's 16- and 32-channel units read a subset
of the 64-channel array in the same way)."""

from __future__ import annotations

import re
from typing import TypeVar

from ..errors import ConfigError
from .beam_table import BeamTable
from .model import Sensor

T = TypeVar("T", int, float)
THIN_NAME = re.compile(r"^(?P<base>.+)-thin(?P<step>[0-9]+)$")


def thin_table(table: BeamTable, step: int) -> BeamTable:
    """Rows 0, step, 2 * step, ... of ``table`` (top row first), with their azimuths, shifts and firing times;
    the driver's ring numbers are renumbered in their old order, so ring order still follows the lasers."""
    if step < 1 or step >= table.beams:
        raise ConfigError(f"beam table thinning: step must be in [1, {table.beams - 1}], got {step}")
    rows = list(range(0, table.beams, step))
    if len(rows) < 2:
        raise ConfigError(f"beam table thinning: every {step}th of {table.beams} beams leaves fewer than 2")

    def pick(vals: tuple[T, ...]) -> tuple[T, ...]:
        return tuple(vals[r] for r in rows) if vals else ()

    ring_to_row: tuple[int, ...] = ()
    if table.ring_to_row:
        new_row = {old: new for new, old in enumerate(rows)}
        kept_rings = [ring for ring, row in enumerate(table.ring_to_row) if row in new_row]  # in ring order
        ring_to_row = tuple(new_row[table.ring_to_row[ring]] for ring in kept_rings)
    return BeamTable(
        pick(table.elevation),
        pick(table.azimuth),
        ring_to_row=ring_to_row,
        pixel_shift=pick(table.pixel_shift),
        beam_origin_m=table.beam_origin_m,
        lidar_z_m=table.lidar_z_m,
        time_offset_s=pick(table.time_offset_s),
        source=f"{table.source}, every {step}th beam",
    )


def thinned_sensor(base: Sensor, step: int) -> Sensor:
    """``base`` (a sensor with a beam table) with every ``step``-th beam, projected by beams like its base."""
    if base.beams is None:
        raise ConfigError(f"sensor {base.name!r} has no beam table to thin (use a *-beams preset)")
    table = thin_table(base.beams, step)
    up, down = table.fov()
    return Sensor(
        f"{base.name}-thin{step}",
        table.beams,
        base.W,
        up,
        down,
        base.min_range,
        base.max_range,
        description=f"{base.description}, thinned to every {step}th beam ({table.beams} beams)",
        beams=table,
        projection="beams",
    )
