"""The simulator fires the sensor's beam table (rolling shutter by default); grid firing stays an option."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools import get_sensor
from sgmos_tools.projection import project
from sgmos_tools.sim import Simulator, build_scene
from sgmos_tools.sim.lidar import Noise


@pytest.fixture(scope="module")
def scene():
    return build_scene(1, duration=0.4)


@pytest.mark.parametrize("name", ["vlp32c-beams", "os0-128-beams"])
def test_fired_scan_keeps_its_pixels_in_beam_mode_but_collides_in_uniform(scene, name):
    sim = Simulator(scene, name)
    assert sim.firing == "sensor" and sim.sweep_motion
    f = sim.render_frame(1)
    s = sim.sensor
    rows, cols = f.ray % s.H, f.ray // s.H  # the simulator's own record of which beam fired when
    shift = np.asarray(s.beams.pixel_shift or [0] * s.H)
    p = project(f.points, s)
    ok = p.row >= 0  # a return just inside max_range from its beam origin can be just beyond it from the sensor's
    assert ok.mean() > 0.999
    assert np.array_equal(p.row[ok], rows[ok]) and np.array_equal(p.col[ok], ((cols + shift[rows]) % s.W)[ok])
    u = project(f.points, s.with_projection("uniform"))
    won = (u.index >= 0).sum() / (u.row >= 0).sum()
    assert won < 0.995  # no longer fits the uniform projection by construction


def test_rolling_shutter_times_and_beam_offsets(scene):
    sim = Simulator(scene, "vlp16-beams", noise=Noise.off())
    f = sim.render_frame(1)
    s = sim.sensor
    period = 1.0 / sim.rate
    cols, rows = f.ray // s.H, f.ray % s.H
    offs = np.asarray(s.beams.time_offset_s)[rows]
    assert np.allclose(f.point_times, (cols / s.W - 0.5) * period + offs)
    assert offs.max() > 3e-5  # VLP-16 lasers fire 2.304 us apart
    still = Simulator(scene, "vlp16-beams", noise=Noise.off(), sweep_motion=False).render_frame(1)
    assert still.point_times is None


def test_grid_firing_is_explicit_and_exact(scene):
    sim = Simulator(scene, "vlp32c-beams", firing="grid", noise=Noise.off())
    assert not sim.sweep_motion
    f = sim.render_frame(0)
    u = project(f.points, get_sensor("vlp32c-beams").with_projection("uniform"))
    assert (u.index >= 0).sum() == (u.row >= 0).sum()  # one ray per pixel centre: never a collision
    assert Simulator(scene, "hdl64-512").firing == "grid"  # uniform presets publish no table
