"""``NAME-thinK``: a published beam table thinned to every K-th beam, judged against the published angles."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools import get_sensor
from sgmos_tools.errors import ConfigError
from sgmos_tools.projection import project
from sgmos_tools.sensors import sensor_vendor
from sgmos_tools.sim import Simulator, build_scene
from sgmos_tools.sim.lidar import Noise


def test_os1_64_thin4_keeps_every_fourth_row_with_its_shift():
    full, thin = get_sensor("os1-64-beams"), get_sensor("os1-64-beams-thin4")
    assert thin.H == 16 and thin.W == full.W and thin.projection == "beams"
    el, sh = np.asarray(full.beams.elevation), np.asarray(full.beams.pixel_shift)
    assert np.array_equal(thin.beams.elevation, el[[0, 4, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44, 48, 52, 56, 60]])
    assert np.array_equal(thin.beams.pixel_shift, sh[0::4]) and thin.beams.staggered
    assert thin.beams.beam_origin_m == full.beams.beam_origin_m
    assert thin.fov_up > el[0] and thin.fov_down < el[60]
    assert sensor_vendor(thin) == "ouster"


def test_vlp32c_thin2_renumbers_the_kept_lasers_in_their_order():
    full, thin = get_sensor("vlp32c-beams"), get_sensor("vlp32c-beams-thin2")
    assert thin.H == 16
    # the published table by laser id, worked out here from the full sensor: the lasers at rows 0, 2, 4, ...
    fr = np.asarray(full.beams.ring_to_row)
    kept_lasers = [laser for laser in range(32) if fr[laser] % 2 == 0]
    want_el = np.asarray(full.beams.elevation)[fr[kept_lasers]]
    want_az = np.asarray(full.beams.azimuth)[fr[kept_lasers]]
    want_t = np.asarray(full.beams.time_offset_s)[fr[kept_lasers]]
    tr = np.asarray(thin.beams.ring_to_row)
    assert sorted(tr.tolist()) == list(range(16))
    assert np.array_equal(np.asarray(thin.beams.elevation)[tr], want_el)
    assert np.array_equal(np.asarray(thin.beams.azimuth)[tr], want_az)
    assert np.array_equal(np.asarray(thin.beams.time_offset_s)[tr], want_t)
    assert sensor_vendor(thin) == "velodyne"


def test_thinned_sensor_round_trips_and_fires_only_its_rows():
    thin = get_sensor("hdl64e-beams-thin4")
    assert type(thin).from_dict(thin.to_dict()) == thin
    f = Simulator(build_scene(3, duration=0.2), thin, noise=Noise.off()).render_frame(1)
    p = project(f.points, thin)
    ok = p.row >= 0
    assert ok.mean() > 0.999 and np.array_equal(p.row[ok], (f.ray % thin.H)[ok])
    el = np.degrees(np.arcsin(f.points[:, 2] / np.linalg.norm(f.points[:, :3], axis=1)))
    near = np.abs(el[:, None] - np.asarray(get_sensor("hdl64e-beams").beams.elevation)[None, :]).argmin(axis=1)
    assert set(np.unique(near).tolist()) <= set(range(0, 64, 4))  # each return on a kept beam of the full table


@pytest.mark.parametrize("name", ["hdl64e-beams-thin0", "hdl64e-beams-thin64", "hdl64-thin2"])
def test_bad_thinning_is_a_one_line_config_error(name):
    with pytest.raises(ConfigError, match="thin|unknown sensor|beam table"):
        get_sensor(name)
