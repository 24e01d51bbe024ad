"""The benchmark scripts' own parsing: setup_line.py must find the README's set-up line and swap in another
checkpoint without touching the rest; train_demo.py's training specs name sensor, seed, actors and pose error."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]


def _script():
    return load_script("setup_line")


def test_reads_the_readme_set_up_line_commands(tmp_path: Path) -> None:
    mod = _script()
    readme = tmp_path / "README.md"
    readme.write_text(
        "intro\n<!-- BEGIN setup -->\n```bash\napt-get install x && pip install . && sgmos-tools simulate out/sim "
        "--frames 6 && sgmos-tools run out/sim/sim.mcap --out 'out/run' --model demo && sgmos-tools evaluate "
        "out/run/store --gt out/run/store\npython -m pytest -q\n```\n<!-- END setup -->\n"
    )
    cmds = mod.readme_commands(readme)
    assert [c[1] for c in cmds] == ["simulate", "run", "evaluate"]
    assert cmds[1] == ["sgmos-tools", "run", "out/sim/sim.mcap", "--out", "out/run", "--model", "demo"]
    swapped = mod.with_model(cmds[1], "/m/old.pt", "old")
    assert swapped == ["sgmos-tools", "run", "out/sim/sim.mcap", "--out", "out/run-old", "--model", "/m/old.pt"]
    assert mod.with_model(cmds[2], "/m/old.pt", "old")[2:] == ["out/run-old/store", "--gt", "out/run-old/store"]


def test_the_repository_readme_line_runs_the_demo_and_evaluates() -> None:
    cmds = _script().readme_commands()
    run = next(c for c in cmds if c[1] == "run")
    assert run[run.index("--model") + 1] == "demo"
    assert cmds[-1][1] == "evaluate"


def test_train_demo_specs_name_sensor_seed_actors_and_pose_error() -> None:
    parse = load_script("train_demo").parse_spec
    assert parse("hdl64e-beams:1") == ("hdl64e-beams", 1, "scripted", False)
    assert parse("os1-64-beams-thin4:24:mixed:noisy") == ("os1-64-beams-thin4", 24, "mixed", True)
    assert parse("vlp32c-beams:20:noisy") == ("vlp32c-beams", 20, "scripted", True)
    for bad in ("hdl64e-beams", "hdl64e-beams:x", "hdl64e-beams:1:parked", "hdl64e-beams:1:mixed:noisy:noisy"):
        with pytest.raises(SystemExit, match="expected SENSOR:SEED"):
            parse(bad)
