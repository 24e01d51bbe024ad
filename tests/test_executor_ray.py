"""`run --executor ray` (and processes) on three simulated sequences gives exactly the bytes of a serial run, on a
one-node local Ray (2 CPUs) and on a two-node `ray.cluster_utils.Cluster`, also when a worker is killed in the
middle of a task (the env-var fault hook of pipelines/executor.py: the worker process exits after writing one
scan's labels, or at the start of a task).

Both Rays are started through `Cluster` with fixed agent ports: on a loaded machine `ray.init(num_cpus=2)` lets
the raylet wait only 15 s for the dashboard agent to report its port, then it aborts (ray-project/ray#65983);
with the ports given it does not wait.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from sgmos_tools.pipelines.executor import FAULT_ENV, ProcessExecutor, RayExecutor
from sgmos_tools.pipelines.run import run_all

ray = pytest.importorskip("ray", reason='Ray is an optional extra: pip install -e ".[test,ray]"')

SEEDS = (3, 4, 5)  # three sequences of a SemanticKITTI-layout root
FRAMES = 6
CHUNK = 4  # segment tasks of 4 scans: every sequence is cut, neighbours read across the cut


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from sgmos_tools.sim.writer import make_sequence

    root = tmp_path_factory.mktemp("ray-data")
    for i, seed in enumerate(SEEDS):
        seq = make_sequence(root / f"sim{seed}", frames=FRAMES, sensor="hdl64-512", seed=seed)
        (root / "sequences").mkdir(exist_ok=True)
        shutil.move(str(seq), root / "sequences" / f"{i:02d}")
        shutil.rmtree(root / f"sim{seed}")
    return root


def _run(dataset: Path, out: Path, executor=None) -> None:
    res = run_all(dataset, out, sensor="hdl64-512", sequences=["all"], executor=executor, chunk=CHUNK)
    assert [s.name for s in res.sequences] == ["00", "01", "02"]
    assert all(s.moving_points > 0 and s.map_points for s in res.sequences)


@pytest.fixture(scope="module")
def serial(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial") / "run"
    _run(dataset, out)
    return out


def _files(root: Path) -> dict[str, bytes]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.suffix == ".json":  # metadata name the run's own folder (map.ply.json: its store)
                data = data.replace(str(root).encode(), b"OUT")
            if p.name == "manifest.json":  # the store's creation time is the one field a rerun must change
                m = json.loads(data)
                m.pop("created", None)
                data = json.dumps(m, sort_keys=True).encode()
            out[str(p.relative_to(root))] = data
    return out


def _same(a: Path, b: Path) -> None:
    fa, fb = _files(a), _files(b)
    assert sorted(fa) == sorted(fb)
    assert sum(k.endswith(".label") and "/predictions/" in k for k in fa) == 3 * FRAMES and "01-map.ply" in fa
    differ = [k for k in fa if fa[k] != fb[k]]
    assert differ == []


def _ports() -> dict[str, int]:
    """Free ports for one node's agents (so that its raylet need not wait for them to pick their own)."""
    import socket

    names = ("metrics_agent_port", "metrics_export_port", "dashboard_agent_listen_port", "runtime_env_agent_port")
    socks = [socket.socket() for _ in names]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = {n: s.getsockname()[1] for n, s in zip(names, socks, strict=True)}
    for s in socks:
        s.close()
    return ports


def _start_cluster(nodes: int, cpus: int):
    from ray.cluster_utils import Cluster

    for attempt in range(2):  # a node can still miss Ray's fixed 30 s start-up wait on a machine under heavy load
        cluster = Cluster()
        try:
            cluster.add_node(num_cpus=cpus, include_dashboard=False, **_ports())
            for _ in range(nodes - 1):
                cluster.add_node(num_cpus=cpus, **_ports())
            break
        except Exception:
            cluster.shutdown()
            if attempt:
                raise
    ray.init(address=cluster.address, log_to_driver=False)
    assert len([n for n in ray.nodes() if n["Alive"]]) == nodes
    return cluster


@pytest.fixture
def local_ray(tmp_path: Path):
    marker = tmp_path / "killed"
    marker.write_text("disarmed")  # the hook fires only while the marker is missing
    os.environ[FAULT_ENV] = f"labelled 01 000002|{marker}"  # inherited by the Ray workers started below
    cluster = _start_cluster(1, 2)
    try:
        yield marker
    finally:
        ray.shutdown()
        cluster.shutdown()
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # ray.init's handler (sys.exit(15)) outlives the shutdown
        os.environ.pop(FAULT_ENV, None)


def test_local_ray_matches_serial_and_survives_a_killed_worker(dataset, serial, local_ray, tmp_path) -> None:
    _run(dataset, tmp_path / "ray", RayExecutor(max_retries=2))
    _same(serial, tmp_path / "ray")
    local_ray.unlink()  # arm: the worker labelling scan 2 of sequence 01 exits right after writing it
    _run(dataset, tmp_path / "ray-fault", RayExecutor(max_retries=2))
    assert local_ray.read_text() == "labelled 01 000002"  # the fault did happen
    _same(serial, tmp_path / "ray-fault")


def test_two_node_cluster_matches_serial_after_a_killed_worker(dataset, serial, tmp_path) -> None:
    marker = tmp_path / "killed"  # armed from the start: the first attempt of the task dies at its start
    os.environ[FAULT_ENV] = f"segment 02 0:4|{marker}"
    cluster = _start_cluster(2, 1)
    try:
        _run(dataset, tmp_path / "cluster", RayExecutor(max_retries=1))
        assert marker.read_text() == "segment 02 0:4"
        _same(serial, tmp_path / "cluster")
    finally:
        ray.shutdown()
        cluster.shutdown()
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # ray.init's handler (sys.exit(15)) outlives the shutdown
        os.environ.pop(FAULT_ENV, None)


def test_process_pool_matches_serial_after_a_killed_worker(dataset, serial, tmp_path, monkeypatch) -> None:
    marker = tmp_path / "killed"
    monkeypatch.setenv(FAULT_ENV, f"labelled 00 000001|{marker}")  # spawned workers inherit it
    _run(dataset, tmp_path / "procs", ProcessExecutor(workers=2, max_retries=1))
    assert marker.exists()
    _same(serial, tmp_path / "procs")
