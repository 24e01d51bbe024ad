"""`--executor ray` without `--ray-address` through the CLI: the command starts its own local Ray with every agent
port fixed (so that the raylet does not wait 15 s for port files, ray-project/ray#65983), writes the bytes of a
serial run and shuts that Ray down again."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from sgmos_tools.cli.main import app
from typer.testing import CliRunner

ray = pytest.importorskip("ray", reason='Ray is an optional extra: pip install -e ".[test,ray]"')

runner = CliRunner()


def _files(root: Path) -> dict[str, bytes]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            data = p.read_bytes().replace(str(root).encode(), b"OUT")
            if p.name == "manifest.json":  # the store's creation time is the one field a rerun must change
                m = json.loads(data)
                m.pop("created", None)
                data = json.dumps(m, sort_keys=True).encode()
            out[str(p.relative_to(root))] = data
    return out


def test_cli_local_ray_start_has_fixed_agent_ports_and_matches_serial(tmp_path: Path, monkeypatch) -> None:
    from sgmos_tools.pipelines import ray_local

    from sgmos_tools.sim.writer import make_sequence

    root = tmp_path / "data"
    (root / "sequences").mkdir(parents=True)
    for i, seed in enumerate((6, 7)):
        seq = make_sequence(tmp_path / f"sim{seed}", frames=2, sensor="hdl64-512", seed=seed)
        shutil.move(str(seq), root / "sequences" / f"{i:02d}")

    chosen: list[dict[str, int]] = []  # what free_ports handed out
    started: list[dict[str, int]] = []  # the ports the started node runs its agents on
    real_ports, real_start = ray_local.free_ports, ray_local.start_local_ray

    def ports_spy(*args, **kwargs):
        chosen.append(real_ports(*args, **kwargs))
        return chosen[-1]

    def spy(*args, **kwargs):
        cluster = real_start(*args, **kwargs)
        started.append(
            {n: getattr(cluster.head_node, n) for n in ("metrics_agent_port", "dashboard_agent_listen_port")}
        )
        assert ray.is_initialized()  # this driver is connected to it
        return cluster

    monkeypatch.setattr(ray_local, "free_ports", ports_spy)
    monkeypatch.setattr(ray_local, "start_local_ray", spy)
    base = ["preprocess", str(root), "--sequence", "all", "--sensor", "hdl64-512", "--poses", "dataset", "--quiet"]
    r = runner.invoke(app, [*base, "--out", str(tmp_path / "serial")])
    assert r.exit_code == 0, r.output
    assert not ray.is_initialized()
    r = runner.invoke(app, [*base, "--out", str(tmp_path / "ray"), "--executor", "ray"])
    assert r.exit_code == 0, r.output
    assert len(started) == 1  # the CLI went through the local start, once
    assert started[0] == {n: chosen[-1][n] for n in started[0]}  # the agents run on the ports given to them
    assert not ray.is_initialized()  # the command shut its Ray down
    fa, fb = _files(tmp_path / "serial"), _files(tmp_path / "ray")
    assert sorted(fa) == sorted(fb) and sum(k.endswith("manifest.json") for k in fa) == 2
    assert [k for k in fa if fa[k] != fb[k]] == []
