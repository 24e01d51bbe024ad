"""Sensor presets and user-defined sensors."""

from __future__ import annotations

import pytest

from sgmos_tools import get_sensor
from sgmos_tools.errors import ConfigError, InputError
from sgmos_tools.sensors import PRESETS, Sensor


def test_presets():
    hdl = get_sensor("hdl64")
    assert (hdl.H, hdl.W, hdl.fov_up, hdl.fov_down) == (64, 2048, 3.0, -25.0)
    assert {"hdl64", "vlp16", "vlp32", "os1-64", "os1-128"} <= set(PRESETS)
    for s in PRESETS.values():  # a beam table fixes the rows (Pandar40P: 40)
        assert s.W % 16 == 0 and (s.H % 16 == 0 or s.beams is not None)
    with pytest.raises(AttributeError):
        hdl.H = 32  # frozen


def test_unknown_sensor_names_presets():
    with pytest.raises(ConfigError, match="hdl64"):
        get_sensor("velodyne-9000")


@pytest.mark.parametrize(("H", "W"), [(60, 2048), (64, 2040), (0, 16)])
def test_multiples_of_16(H, W):
    with pytest.raises(ConfigError, match="multiples of 16"):
        Sensor("bad", H, W, 3.0, -25.0)


def test_fov_order():
    with pytest.raises(ConfigError, match="fov_up"):
        Sensor("bad", 64, 2048, -25.0, 3.0)


def test_user_sensor_toml_and_yaml(tmp_path):
    toml = tmp_path / "hesai.toml"
    toml.write_text('[sensor]\nname = "pandar"\nH = 32\nW = 1024\nfov_up = 15.0\nfov_down = -16.0\nmax_range = 150\n')
    s = get_sensor(str(toml))
    assert (s.name, s.H, s.W, s.max_range) == ("pandar", 32, 1024, 150.0)
    yaml = tmp_path / "mine.yaml"
    yaml.write_text("H: 16\nW: 512\nfov_up: 15\nfov_down: -15\nmeans: [1, 2, 3, 4, 5]\nstds: [1, 1, 1, 1, 1]\n")
    s2 = get_sensor(yaml)
    assert s2.name == "mine" and s2.means == (1.0, 2.0, 3.0, 4.0, 5.0)
    assert Sensor.from_dict(s2.to_dict()) == s2


def test_user_sensor_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("H = 30\nW = 1024\nfov_up = 1\nfov_down = -1\n")
    with pytest.raises(InputError, match=r"bad\.toml.*multiples of 16"):
        get_sensor(bad)
    broken = tmp_path / "broken.yaml"
    broken.write_text("H: [\n")
    with pytest.raises(InputError, match="broken.yaml"):
        get_sensor(broken)
    with pytest.raises(InputError, match="not found"):
        get_sensor(tmp_path / "missing.toml")
    extra = tmp_path / "extra.toml"
    extra.write_text("H = 16\nW = 16\nfov_up = 1\nfov_down = -1\ncolour = 3\n")
    with pytest.raises(InputError, match="colour"):
        get_sensor(extra)


def test_with_resolution():
    s = get_sensor("hdl64").with_resolution(W=512)
    assert (s.H, s.W) == (64, 512) and s.fov_up == 3.0
