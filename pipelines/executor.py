"""Where a pipeline's tasks run: in this process, in a local process pool, or on a Ray cluster.

Pipelines cut their work into `Task`s (a module-level function and its arguments; results are small summaries,
the data go through the stores on a filesystem every worker can reach) and hand them to an executor, which only
decides where they run. Tasks are idempotent (the stores' writes are atomic and resumable), so a task whose worker
died is simply run again (``max_retries``). One progress bar per stage on the driver counts finished tasks.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sgmos_tools.errors import ConfigError, SgmosError, TaskError

from .progress import NullProgress, Progress

EXECUTORS = ("serial", "processes", "ray")
DEFAULT_CHUNK = 100  # scans per segment task on processes / Ray
# tests only: "NAME_SUBSTRING|MARKER_FILE" makes the first attempt of a matching task exit its worker process
FAULT_ENV = "SGMOS_TEST_KILL_TASK"


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args, **kwargs, progress=...)`` (a module-level function, so that workers can
    import it; ``progress`` is the driver's display when it runs here, else None); ``name`` identifies it in
    errors; ``gpu``: it asks for ``--gpus-per-task`` of a GPU where the executor schedules resources (Ray)."""

    name: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)
    gpu: bool = False


def run_task(task: Task, progress: Progress | None = None) -> tuple[Any, float]:
    """Run one task where it was sent (the fault hook of the tests first); ``progress`` only in this process.
    Returns (its result, its seconds)."""
    t0 = time.perf_counter()
    fault_point(task.name)
    kwargs = dict(task.kwargs)
    if progress is not None:
        kwargs["progress"] = progress
    return task.fn(*task.args, **kwargs), time.perf_counter() - t0


def fault_point(name: str) -> None:
    """The tests' injected fault: the worker process exits here on the first attempt (tasks call it at their
    start and pipelines after each scan written, so a test can kill a worker in the middle of a task)."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    pattern, _, marker = spec.partition("|")
    if pattern and pattern in name and marker and not Path(marker).exists():
        Path(marker).write_text(name)
        os._exit(17)


def _died(task: Task, times: int, max_retries: int) -> TaskError:
    return TaskError(f"task {task.name}: its worker died {times} times (--max-retries {max_retries})")


class _Base:
    """``map`` for every executor: results in task order; ``last_seconds`` holds each task's own seconds."""

    kind = "serial"
    last_seconds: list[float]

    def map(self, tasks: Sequence[Task], stage: str, progress: Progress | None = None) -> list[Any]:
        """Run ``tasks`` (one progress bar ``stage`` on the driver) and return their results in order."""
        pairs = self._map(list(tasks), stage, progress)
        self.last_seconds = [sec for _, sec in pairs]
        return [res for res, _ in pairs]

    def _map(self, tasks: Sequence[Task], stage: str, progress: Progress | None) -> list[tuple[Any, float]]:
        raise NotImplementedError

    def close(self) -> None:
        """Release what the executor started (a local Ray)."""


class SerialExecutor(_Base):
    """Every task in this process, in order; each task's own progress bars are shown."""

    kind = "serial"

    def __init__(self, max_retries: int = 0) -> None:
        self.max_retries = max_retries

    def _map(self, tasks: Sequence[Task], stage: str, progress: Progress | None = None) -> list[Any]:
        progress = progress or NullProgress()
        out = []
        for task in tasks:
            for attempt in range(self.max_retries + 1):
                try:
                    out.append(run_task(task, progress))
                    break
                except SgmosError:
                    raise  # bad input or options: running it again gives the same answer
                except Exception:
                    if attempt == self.max_retries:
                        raise
        return out


class ProcessExecutor(_Base):
    """A local pool of worker processes; a pool broken by a dead worker is replaced and unfinished tasks rerun."""

    kind = "processes"

    def __init__(self, workers: int = 0, max_retries: int = 2) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.max_retries = max_retries

    def _map(self, tasks: Sequence[Task], stage: str, progress: Progress | None = None) -> list[Any]:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        progress = progress or NullProgress()
        results: dict[int, Any] = {}
        attempts = dict.fromkeys(range(len(tasks)), 0)
        ctx = mp.get_context("spawn")  # no forked numba / torch / Open3D thread state
        with progress.task(stage, total=len(tasks), unit="tasks") as bar:
            while len(results) < len(tasks):
                todo = [i for i in range(len(tasks)) if i not in results]
                with ProcessPoolExecutor(max_workers=min(self.workers, len(todo)), mp_context=ctx) as pool:
                    pending = {pool.submit(run_task, tasks[i]): i for i in todo}
                    broken = False
                    while pending and not broken:
                        done, _ = wait(pending, return_when=FIRST_COMPLETED)
                        for fut in done:
                            i = pending.pop(fut)
                            try:
                                results[i] = fut.result()
                                bar.advance()
                            except SgmosError:
                                raise
                            except BrokenProcessPool:
                                broken = True
                                attempts[i] += 1
                                if attempts[i] > self.max_retries:
                                    raise _died(tasks[i], attempts[i], self.max_retries) from None
                            except Exception:
                                attempts[i] += 1
                                if attempts[i] > self.max_retries:
                                    raise
                    if broken:  # every task still in flight died with the pool; they run again
                        for fut, i in pending.items():
                            if fut.done() and not fut.exception():
                                results[i] = fut.result()
                                bar.advance()
        return [results[i] for i in range(len(tasks))]


class RayExecutor(_Base):
    """Ray tasks (a local Ray unless ``address`` names a cluster, e.g. 'auto'); Ray reruns tasks whose worker died."""

    kind = "ray"

    def __init__(self, address: str | None = None, max_retries: int = 2, gpus_per_task: float = 0.0) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError('--executor ray needs Ray: pip install "sgmos-tools[ray]"') from None
        self.ray = ray
        self.max_retries = max_retries
        self.gpus_per_task = gpus_per_task
        self._started = False
        self._cluster: Any = None  # the local Ray this executor started (None: joined one)
        # ray.init installs a SIGTERM handler (sys.exit(15)) that outlives ray.shutdown; close() puts ours back
        self._sigterm: Any = signal.getsignal(signal.SIGTERM)
        if not ray.is_initialized():
            env = {k: v for k, v in os.environ.items() if k == FAULT_ENV}
            kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False}
            if env:
                kwargs["runtime_env"] = {"env_vars": env}
            if address is None:  # a local Ray with fixed agent ports: a plain ray.init() can abort under load
                from .ray_local import local_gpus, start_local_ray

                kwargs.pop("address")
                kwargs.pop("include_dashboard")
                gpus = local_gpus() if gpus_per_task > 0 else 0
                self._cluster = start_local_ray(ray, num_gpus=gpus, init_kwargs=kwargs)
            else:
                try:
                    ray.init(**kwargs)
                except ConnectionError as e:
                    raise ConfigError(f"cannot reach the Ray cluster at {address!r}: {e}") from None
            self._started = True
        self._remote = ray.remote(run_task)

    def _map(self, tasks: Sequence[Task], stage: str, progress: Progress | None = None) -> list[Any]:
        ray = self.ray
        progress = progress or NullProgress()
        refs = []
        for t in tasks:
            opts: dict[str, Any] = {"max_retries": self.max_retries, "retry_exceptions": False}
            if t.gpu and self.gpus_per_task > 0:
                opts["num_gpus"] = self.gpus_per_task
            refs.append(self._remote.options(**opts).remote(t))
        index = {r: i for i, r in enumerate(refs)}
        results: dict[int, Any] = {}
        with progress.task(stage, total=len(tasks), unit="tasks") as bar:
            left = list(refs)
            while left:
                done, left = ray.wait(left, num_returns=1)
                for ref in done:
                    try:
                        results[index[ref]] = ray.get(ref)
                    except ray.exceptions.RayTaskError as e:
                        cause = getattr(e, "cause", None)
                        if isinstance(cause, SgmosError):
                            raise cause from None
                        raise
                    except ray.exceptions.WorkerCrashedError:
                        raise _died(tasks[index[ref]], self.max_retries + 1, self.max_retries) from None
                    bar.advance()
        return [results[i] for i in range(len(tasks))]

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False
        if self._cluster is not None:
            self._cluster.shutdown()
            self._cluster = None
        if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) != self._sigterm:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if self._sigterm is None else self._sigterm)


Executor = SerialExecutor | ProcessExecutor | RayExecutor


def make_executor(
    kind: str = "serial",
    *,
    ray_address: str | None = None,
    max_retries: int = 2,
    gpus_per_task: float = 0.0,
    workers: int = 0,
) -> Executor:
    """The executor named by ``--executor``, validated (a one-line error for a bad choice)."""
    if kind not in EXECUTORS:
        raise ConfigError(f"--executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    if max_retries < 0:
        raise ConfigError("--max-retries must be >= 0")
    if gpus_per_task < 0:
        raise ConfigError("--gpus-per-task must be >= 0 (fractions share a GPU)")
    if ray_address is not None and kind != "ray":
        raise ConfigError("--ray-address needs --executor ray")
    if kind == "serial":
        return SerialExecutor(max_retries=max_retries)
    if kind == "processes":
        return ProcessExecutor(workers=workers, max_retries=max_retries)
    return RayExecutor(ray_address, max_retries=max_retries, gpus_per_task=gpus_per_task)


def chunks(n: int, size: int | None) -> list[range]:
    """Scan ranges of at most ``size`` (None: all) covering 0..n-1 in order."""
    size = n if size is None else size
    if size < 1:
        raise ConfigError("--chunk must be at least 1 scan")
    return [range(a, min(a + size, n)) for a in range(0, n, size)]


def default_chunk(executor: Executor, chunk: int | None) -> int | None:
    """Scans per segment task: all of a sequence in this process, else ``DEFAULT_CHUNK`` so sequences spread."""
    if chunk is not None:
        return chunk
    return None if executor.kind == "serial" else DEFAULT_CHUNK


def run_one(executor: Executor | None, name: str, fn: Callable[..., Any], *args: Any, progress: Progress | None = None,
            **kwargs: Any) -> Any:  # fmt: skip
    """One task on ``executor`` (default: here), e.g. build-map of one store: the same code path as a fleet."""
    return (executor or SerialExecutor()).map([Task(name, fn, args, kwargs)], name, progress)[0]
