"""A local Ray for ``--executor ray`` without ``--ray-address``, started so that a loaded machine cannot abort it.

A plain ``ray.init()`` lets each agent pick its own port and write it to a file; the raylet waits a fixed 15 s for
those files and then exits (ray-project/ray#65983: slow agent start under load, not configurable). Here the head
node is started through ``ray.cluster_utils.Cluster`` with every agent port given (free ports picked here), so the
raylet has nothing to wait for; without a dashboard; with this machine's CPUs, and its GPUs when tasks ask for
them. A start that still fails (the 30 s node wait of a very slow machine, a port taken in between) is tried once
more with fresh ports.
"""

from __future__ import annotations

import inspect
import os
import socket
from typing import Any

AGENT_PORTS = ("metrics_agent_port", "metrics_export_port", "dashboard_agent_listen_port", "runtime_env_agent_port")
OBJECT_STORE_BYTES = 512 << 20  # results travel through the stores, only small summaries through Ray's object store
START_ATTEMPTS = 2


def free_ports(names: tuple[str, ...] = AGENT_PORTS) -> dict[str, int]:
    """One currently free localhost TCP port per name (bound together, so they differ)."""
    socks = [socket.socket() for _ in names]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return {n: s.getsockname()[1] for n, s in zip(names, socks, strict=True)}
    finally:
        for s in socks:
            s.close()


def local_gpus() -> int:
    """GPUs this process can see (torch's count; 0 without CUDA)."""
    import torch

    return int(torch.cuda.device_count()) if torch.cuda.is_available() else 0


def start_local_ray(ray: Any, *, num_gpus: int = 0, init_kwargs: dict[str, Any] | None = None) -> Any:
    """Start a one-node local Ray with fixed agent ports and connect this driver; returns the cluster to shut down."""
    from ray.cluster_utils import Cluster

    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # newer Rays default a Cluster to token auth (writing ~/.ray/auth_token); a plain ray.init() uses none
    opts = {"enable_token_auth": False} if "enable_token_auth" in inspect.signature(Cluster).parameters else {}
    for attempt in range(START_ATTEMPTS):
        cluster = Cluster(shutdown_at_exit=True, **opts)
        try:
            cluster.add_node(num_cpus=cpus, num_gpus=num_gpus, object_store_memory=OBJECT_STORE_BYTES,
                             include_dashboard=False, **free_ports())  # fmt: skip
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
