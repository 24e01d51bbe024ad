"""Beam tables of the presets against the published angles, and the Ouster metadata reader."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sgmos_tools import get_sensor
from sgmos_tools.errors import ConfigError, InputError
from sgmos_tools.sensors import PRESETS, Sensor

OUSTER_JSON = "OS-1-128_v2.3.0_1024x10.json"


def _by_ring(sensor: Sensor) -> tuple[np.ndarray, np.ndarray]:
    """(elevation, azimuth offset) per driver ring id, degrees."""
    t = sensor.beams
    rows = np.asarray(t.ring_to_row or range(t.beams))
    return np.asarray(t.elevation)[rows], np.asarray(t.azimuth or [0.0] * t.beams)[rows]


def test_hdl64e_two_blocks_as_cited_for_kitti():
    el = np.asarray(get_sensor("hdl64e-beams").beams.elevation)
    upper, lower = el[:32], el[32:]
    assert upper[0] == pytest.approx(2.0) and upper[-1] == pytest.approx(-8.33)
    assert lower[0] == pytest.approx(-8.83) and lower[-1] == pytest.approx(-24.33)
    assert np.allclose(np.diff(upper), -1 / 3, atol=2e-3) and np.allclose(np.diff(lower), -0.5, atol=1e-3)


def test_vlp16_by_laser_id():
    el, az = _by_ring(get_sensor("vlp16-beams"))
    assert el.tolist() == [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15]  # VLP-16 manual
    assert not az.any()
    t = get_sensor("vlp16-beams").beams
    assert np.asarray(t.time_offset_s)[np.asarray(t.ring_to_row)][15] == pytest.approx(15 * 2.304e-6)


def test_vlp32c_by_laser_id():
    el, az = _by_ring(get_sensor("vlp32c-beams"))
    # VLP-32C manual, laser id: elevation, azimuth offset (clockwise; ours counter-clockwise)
    for laser, e, a in [(0, -25.0, 1.4), (1, -1.0, -4.2), (3, -15.639, -1.4), (29, 15.0, -1.4), (31, -1.333, -1.4)]:
        assert el[laser] == pytest.approx(e) and az[laser] == pytest.approx(-a)
    assert set(np.round(np.abs(az), 3).tolist()) == {1.4, 4.2}


def test_pandar40p_by_line():
    el, az = _by_ring(get_sensor("pandar40p-beams"))
    assert el.size == 40 and el[0] == 15 and el[-1] == -25 and el[38] == -19
    assert el[6] == pytest.approx(1.67) and az[6] == pytest.approx(-3.125) and az[7] == pytest.approx(5.208)


def test_vls128_by_laser_id():
    """Against ros-drivers/velodyne params/VLS128.yaml (radians; the driver's rot_correction is our offset)."""
    el, az = _by_ring(get_sensor("vls128-beams"))
    t = get_sensor("vls128-beams").beams
    yaml_rows = [  # laser_id, vert_correction, rot_correction (radians, typed from the yaml)
        (0, -0.2049365607691742, -0.1108982206717197),
        (7, 0.022863813201125717, 0.1108982206717197),
        (36, -0.4363323129985824, 0.015899949485668342),
        (59, 0.2617993877991494, -0.015899949485668342),
        (83, -0.00017453292519943296, -0.015899949485668342),
        (97, -0.18057176441133332, -0.07937757438070212),
        (127, 0.007504915783575617, 0.1108982206717197),
    ]
    for laser, vert, rot in yaml_rows:
        assert el[laser] == pytest.approx(np.degrees(vert), abs=1e-3) and az[laser] == pytest.approx(
            np.degrees(rot), abs=1e-3
        )
    assert el.size == 128 and el.max() == 15 and el.min() == -25 and len(set(el.tolist())) == 128
    times = np.asarray(t.time_offset_s)[np.asarray(t.ring_to_row)]  # rawdata.cc: 8 lasers a group, 2.665 us apart
    assert times[7] == 0 and times[8] == pytest.approx(2.665e-6) and times[64] == pytest.approx(9 * 2.665e-6)
    assert times.max() == pytest.approx(16 * 2.665e-6) and get_sensor("vls128-beams").W == 1872


@pytest.mark.parametrize(
    ("name", "first_alt", "last_alt", "first_az", "shift0", "origin_mm"),
    [
        ("os1-64-beams", 16.729, -16.679, 3.073, 19, 12.163),  # ouster-sdk 2_1_2_os1-991913000010-64.json
        ("os0-128-beams", 45.75, -46.26, 11.24, 64, 27.67),  # ouster-sdk OS-0-128-U1_v2.3.0_1024x10.json
        ("os2-128-beams", 10.76, -11.09, 2.07, 12, 13.762),  # ouster-sdk OS-2-128-U1_v2.3.0_1024x10.json
    ],
)
def test_ouster_presets_against_published_metadata(name, first_alt, last_alt, first_az, shift0, origin_mm):
    t = get_sensor(name).beams
    assert (t.elevation[0], t.elevation[-1]) == (first_alt, last_alt)
    assert t.azimuth[0] == -first_az and t.pixel_shift[0] == shift0
    assert t.beam_origin_m == pytest.approx(origin_mm / 1000)


def test_os1_128_preset_is_the_real_units_metadata(ouster_root):
    meta = json.loads((ouster_root / OUSTER_JSON).read_text())
    t = get_sensor("os1-128-beams").beams
    assert list(t.elevation) == meta["beam_altitude_angles"]
    assert [-a for a in t.azimuth] == meta["beam_azimuth_angles"]
    assert list(t.pixel_shift) == meta["data_format"]["pixel_shift_by_row"]
    assert t.lidar_z_m == pytest.approx(meta["lidar_to_sensor_transform"][11] / 1000)


def test_uniform_presets_unchanged():
    assert {k: (s.H, s.W, s.fov_up, s.fov_down, s.projection) for k, s in PRESETS.items() if s.beams is None} == {
        "hdl64": (64, 2048, 3.0, -25.0, "uniform"),
        "hdl64-512": (64, 512, 3.0, -25.0, "uniform"),
        "vlp16": (16, 1024, 15.0, -15.0, "uniform"),
        "vlp32": (32, 2048, 15.0, -25.0, "uniform"),
        "os1-64": (64, 1024, 22.5, -22.5, "uniform"),
        "os1-128": (128, 1024, 22.5, -22.5, "uniform"),
    }
    assert "beams" not in PRESETS["hdl64"].to_dict()  # old manifests and checkpoints keep their keys


def test_sensor_round_trip_and_rules():
    s = get_sensor("vlp32c-beams")
    assert Sensor.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    u = s.with_projection("uniform")
    assert u.projection == "uniform" and u.beams == s.beams
    with pytest.raises(ConfigError, match="rows cannot change"):
        s.with_resolution(H=64)
    with pytest.raises(ConfigError, match="columns cannot change"):
        get_sensor("os1-128-beams").with_resolution(W=512)
    with pytest.raises(ConfigError, match="needs a beam table"):
        Sensor("x", 64, 512, 3.0, -25.0, projection="beams")


def test_sensor_option_reads_real_ouster_metadata(ouster_root):
    s = get_sensor(str(ouster_root / OUSTER_JSON))
    assert (s.H, s.W, s.projection) == (128, 1024, "beams")
    assert s.beams == get_sensor("os1-128-beams").beams
    assert s.beams.beam_origin_m == pytest.approx(0.015806)


def test_nested_firmware_layout_reads_the_same(ouster_root, tmp_path):
    """Firmware >= 2.1 nests the same keys (beam_intrinsics, lidar_data_format, ...): same sensor."""
    flat = json.loads((ouster_root / OUSTER_JSON).read_text())
    nested = {
        "beam_intrinsics": {
            "beam_altitude_angles": flat["beam_altitude_angles"],
            "beam_azimuth_angles": flat["beam_azimuth_angles"],
            "lidar_origin_to_beam_origin_mm": flat["lidar_origin_to_beam_origin_mm"],
        },
        "lidar_data_format": flat["data_format"],
        "config_params": {"lidar_mode": flat["lidar_mode"]},
        "lidar_intrinsics": {"lidar_to_sensor_transform": flat["lidar_to_sensor_transform"]},
        "sensor_info": {"prod_line": flat["prod_line"]},
    }
    path = tmp_path / "nested.json"
    path.write_text(json.dumps(nested))
    assert get_sensor(str(path)).beams == get_sensor(str(ouster_root / OUSTER_JSON)).beams


def test_bad_ouster_metadata_names_the_file(ouster_root, tmp_path):
    flat = json.loads((ouster_root / OUSTER_JSON).read_text())
    cases = {
        "short.json": lambda d: d.update(beam_altitude_angles=d["beam_altitude_angles"][:10]),
        "noshift.json": lambda d: d["data_format"].pop("pixel_shift_by_row"),
        "nan.json": lambda d: d["beam_azimuth_angles"].__setitem__(3, "x"),
        "unsorted.json": lambda d: d["beam_altitude_angles"].reverse(),
    }
    for name, damage in cases.items():
        d = json.loads(json.dumps(flat))
        damage(d)
        (tmp_path / name).write_text(json.dumps(d))
        with pytest.raises(InputError, match=name.replace(".", r"\.")):
            get_sensor(str(tmp_path / name))


def test_cli_refuses_bad_metadata_in_one_line(ouster_root, tmp_path):
    from typer.testing import CliRunner

    from sgmos_tools.cli.main import app

    bad = tmp_path / "meta.json"
    bad.write_text(json.dumps({"beam_altitude_angles": [1.0, 0.0], "data_format": {"pixels_per_column": 2}}))
    res = CliRunner().invoke(
        app, ["preprocess", str(ouster_root / "sequences" / "00"), "--out", str(tmp_path / "s"), "--sensor", str(bad)]
    )
    assert res.exit_code == 2 and "meta.json" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "s").exists()
