"""`--executor ray` without `--ray-address` through the CLI: the command starts its own local Ray with every agent
port fixed (so that the raylet does not wait 15 s for port files, ray-project/ray#65983), writes the bytes of a
serial run and shuts that Ray down again."""

from __future__ import annotations

import json
import shutil
import signal
from pathlib import Path

import pytest
from typer.testing import CliRunner

from sgmos_tools.cli.main import app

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
        started.append({n: getattr(cluster.head_node, n) for n in ray_local.AGENT_PORTS})
        started[-1]["gcs_server_port"] = int(cluster.head_node.gcs_address.rsplit(":", 1)[1])
        assert ray.is_initialized()  # this driver is connected to it
        return cluster

    monkeypatch.setattr(ray_local, "free_ports", ports_spy)
    monkeypatch.setattr(ray_local, "start_local_ray", spy)
    base = ["preprocess", str(root), "--sequence", "all", "--sensor", "hdl64-512", "--poses", "dataset", "--quiet"]
    r = runner.invoke(app, [*base, "--out", str(tmp_path / "serial")])
    assert r.exit_code == 0, r.output
    assert not ray.is_initialized()
    sigterm = signal.getsignal(signal.SIGTERM)
    r = runner.invoke(app, [*base, "--out", str(tmp_path / "ray"), "--executor", "ray"])
    assert r.exit_code == 0, r.output
    # ray.init's SIGTERM handler (sys.exit(15)) does not outlive the command (a late SIGTERM is not an exit status)
    assert signal.getsignal(signal.SIGTERM) == sigterm
    assert len(started) == 1  # the CLI went through the local start, once
    assert started[0] == {n: chosen[-1][n] for n in started[0]}  # the GCS and agents run on the ports given to them
    assert not ray.is_initialized()  # the command shut its Ray down
    fa, fb = _files(tmp_path / "serial"), _files(tmp_path / "ray")
    assert sorted(fa) == sorted(fb) and sum(k.endswith("manifest.json") for k in fa) == 2
    assert [k for k in fa if fa[k] != fb[k]] == []


def test_free_ports_are_distinct_and_cover_every_self_binding_part() -> None:
    from sgmos_tools.pipelines import ray_local

    ports = ray_local.free_ports()
    assert set(ports) == set(ray_local.NODE_PORTS) and {"gcs_server_port", *ray_local.AGENT_PORTS} <= set(ports)
    assert len(set(ports.values())) == len(ports) and all(1024 <= p <= 65535 for p in ports.values())


def test_ports_not_taken_names_the_agents_off_their_port() -> None:
    from types import SimpleNamespace

    from sgmos_tools.pipelines import ray_local

    given = {
        "gcs_server_port": 5,
        "metrics_agent_port": 1,
        "dashboard_agent_listen_port": 2,
        "runtime_env_agent_port": 3,
    }
    node = SimpleNamespace(metrics_agent_port=1, dashboard_agent_listen_port=-1, runtime_env_agent_port=4)
    assert ray_local.ports_not_taken(node, given) == ["dashboard_agent_listen_port", "runtime_env_agent_port"]
    assert ray_local.ports_not_taken(SimpleNamespace(metrics_agent_port=1, dashboard_agent_listen_port=2,
                                                     runtime_env_agent_port=3), given) == []  # fmt: skip


def test_a_start_with_an_agent_off_its_port_is_retried_with_fresh_ports(monkeypatch) -> None:
    from sgmos_tools.pipelines import ray_local

    handed: list[dict[str, int]] = []
    real_ports, real_check = ray_local.free_ports, ray_local.ports_not_taken
    checks: list[list[str]] = []

    def ports_spy(*args, **kwargs):
        handed.append(real_ports(*args, **kwargs))
        return handed[-1]

    def check(node, given):  # the first start is reported as the CI case: the dashboard agent without its port
        checks.append(real_check(node, given) if checks else ["dashboard_agent_listen_port"])
        return checks[-1]

    monkeypatch.setattr(ray_local, "free_ports", ports_spy)
    monkeypatch.setattr(ray_local, "ports_not_taken", check)
    cluster = ray_local.start_local_ray(ray)
    try:
        assert len(handed) == 2 and handed[0] != handed[1]  # fresh ports for the second try
        assert checks == [["dashboard_agent_listen_port"], []]
        assert cluster.head_node.dashboard_agent_listen_port == handed[1]["dashboard_agent_listen_port"]
        assert ray.is_initialized()
    finally:
        ray.shutdown()
        cluster.shutdown()
