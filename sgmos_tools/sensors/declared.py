"""The sensor an input declares itself: a simulation's ``sim.json``, or an Ouster metadata JSON beside a log.

``preprocess`` and ``run`` use it when no ``--sensor`` is given, and refuse an explicit ``--sensor`` whose image
size differs from it (unless forced), so a 64 x 512 simulation is never silently projected at 64 x 2048.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ConfigError, InputError
from .model import Sensor


def _sim_sensor(path: Path) -> Sensor | None:
    try:
        doc = json.loads(path.read_text())
        params = doc.get("params", doc)
        if params.get("format") != "sgmos-sim" or not isinstance(params.get("sensor"), dict):
            return None
        return Sensor.from_dict(dict(params["sensor"]))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        return None
    except ConfigError as e:
        raise InputError(path, f"bad sensor in sim.json: {e}") from None


def _ouster_beside(folder: Path) -> tuple[Sensor, Path] | None:
    from .ouster import is_ouster_metadata, sensor_from_ouster

    found = []
    for f in sorted(folder.glob("*.json")):
        try:
            data = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            continue
        if is_ouster_metadata(data):
            found.append((sensor_from_ouster(data, f), f))
    if len(found) > 1:
        names = ", ".join(f.name for _, f in found)
        raise InputError(folder, f"holds several Ouster metadata files ({names}); pick one with --sensor")
    return found[0] if found else None


def data_sensor(input: str | Path) -> tuple[Sensor, Path] | None:
    """(sensor, the file that says so) for an input path, or None when the data does not say."""
    p = Path(input)
    folder = p if p.is_dir() else p.parent
    # a sequence folder, a dataset root (sequences/NN/sim.json) or a folder above it
    for cand in [folder / "sim.json", *sorted(folder.glob("sequences/*/sim.json"))]:
        if cand.is_file() and (s := _sim_sensor(cand)) is not None:
            return s, cand
    for f in (folder, folder.parent, folder.parent.parent) if p.is_dir() else (folder,):
        if (hit := _ouster_beside(f)) is not None:
            return hit
    return None


def check_declared(chosen: Sensor, declared: tuple[Sensor, Path] | None, force: bool) -> None:
    """Refuse a chosen sensor whose image size differs from the one the data declares, unless forced. The
    declared beam table itself in a uniform image of other columns fits (`run` reads tables so)."""
    if declared is None or force:
        return
    d, path = declared
    if chosen.projection == "uniform" and chosen.beams is not None and chosen.beams == d.beams and chosen.H == d.H:
        return
    if (chosen.H, chosen.W) != (d.H, d.W):
        raise ConfigError(
            f"--sensor {chosen.name} ({chosen.H}x{chosen.W}) does not fit the data: {path} declares {d.name} "
            f"({d.H}x{d.W}); leave --sensor out to use it, or add --force"
        )
