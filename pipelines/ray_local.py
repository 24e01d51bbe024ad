"""A local Ray for ``--executor ray`` without ``--ray-address``, started so that a loaded machine cannot abort it.

A plain ``ray.init()`` lets each agent pick its own port and write it to a file; the raylet waits a fixed 15 s for
those files and then exits (ray-project/ray#65983: slow agent start under load, not configurable). Here the head
node is started through ``ray.cluster_utils.Cluster`` with every agent port given (free ports picked here), so the
raylet has nothing to wait for; without a dashboard; with this machine's CPUs, and its GPUs when tasks ask for
them. The GCS, node manager and object manager get ports from the same set too: left to pick their own, one of them
can take a port just handed to an agent, which then runs without it (seen in CI: the dashboard agent at -1). A start
that still fails, or whose agents do not run on the ports given (the 30 s node wait of a very slow machine, a port
taken in between by another process), is tried once more with fresh ports.
"""

from __future__ import annotations

import inspect
import os
import socket
from typing import Any

AGENT_PORTS = ("metrics_agent_port", "metrics_export_port", "dashboard_agent_listen_port", "runtime_env_agent_port")
NODE_PORTS = ("gcs_server_port", "node_manager_port", "object_manager_port", *AGENT_PORTS)
OBJECT_STORE_BYTES = 512 << 20  # results travel through the stores, only small summaries through Ray's object store
START_ATTEMPTS = 2


def free_ports(names: tuple[str, ...] = NODE_PORTS) -> dict[str, int]:
    """One currently free localhost TCP port per name (bound together, so they differ)."""
    socks = [socket.socket() for _ in names]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return {n: s.getsockname()[1] for n, s in zip(names, socks, strict=True)}
    finally:
        for s in socks:
            s.close()


def ports_not_taken(node: Any, given: dict[str, int]) -> list[str]:
    """The agent ports the started node does not run on as given (names, in AGENT_PORTS order)."""
    return [n for n in AGENT_PORTS if n in given and getattr(node, n, None) != given[n]]


def local_gpus() -> int:
    """GPUs this process can see (torch's count; 0 without CUDA)."""
    import torch

    return int(torch.cuda.device_count()) if torch.cuda.is_available() else 0


def start_local_ray(ray: Any, *, num_gpus: int = 0, init_kwargs: dict[str, Any] | None = None) -> Any:
    """Start a one-node local Ray with fixed agent ports and connect this driver; returns the cluster to shut down."""
    from ray.cluster_utils import Cluster

    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # newer Rays default a Cluster to token auth (writing ~/.ray/auth_token); a plain ray.init() uses none
    opts: dict[str, Any] = (
        {"enable_token_auth": False} if "enable_token_auth" in inspect.signature(Cluster).parameters else {}
    )
    for attempt in range(START_ATTEMPTS):
        cluster = Cluster(shutdown_at_exit=True, **opts)
        ports: dict[str, Any] = free_ports()  # add_node's keyword arguments (its stubs type each one)
        try:
            node = cluster.add_node(num_cpus=cpus, num_gpus=num_gpus, object_store_memory=OBJECT_STORE_BYTES,
                                    include_dashboard=False, **ports)  # fmt: skip
            missed = ports_not_taken(node, ports)
            if missed:
                raise RuntimeError(f"local Ray started without its agents on the given ports: {', '.join(missed)}")
            break
        except Exception:
            cluster.shutdown()
            if attempt == START_ATTEMPTS - 1:
                raise
    try:
        ray.init(address=cluster.address, **(init_kwargs or {}))
    except BaseException:
        cluster.shutdown()
        raise
    return cluster
