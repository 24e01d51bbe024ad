"""What every command shares: option types that mean the same everywhere, error handling, consoles."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

F = TypeVar("F", bound=Callable[..., Any])

SensorOpt = Annotated[
    str,
    typer.Option(
        "--sensor",
        help="Sensor preset (hdl64, hdl64-512, vlp16, vlp32, os1-64, os1-128, or a *-beams table preset), a "
        ".toml/.yaml sensor file or an Ouster metadata .json.",
        show_default=True,
    ),
]
DataSensorOpt = Annotated[
    str | None,
    typer.Option(
        "--sensor",
        help="Sensor preset (hdl64, hdl64-512, vlp16, vlp32, os1-64, os1-128, *-beams), a .toml/.yaml sensor file "
        "or an Ouster metadata .json; default: the data's own (sim.json, an Ouster .json beside it; with --model "
        "the checkpoint's), else hdl64.",
    ),
]
OptionalSensorOpt = Annotated[
    str | None,
    typer.Option("--sensor", help="Sensor preset or .toml/.yaml file; default: the store's or checkpoint's sensor."),
]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output written with other parameters.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON instead of tables.")]
DeviceOpt = Annotated[
    str, typer.Option("--device", help="Torch device: auto (CUDA when present), cpu, cuda or cuda:N.")
]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
StoreArg = Annotated[Path, typer.Argument(help="A sequence store written by `sgmos-tools preprocess`.")]
PosesOpt = Annotated[
    str,
    typer.Option(
        help="auto (dataset poses if any, else KISS-ICP), kiss-icp, dataset, or a KITTI pose file (LiDAR frame)."
    ),
]
SequenceOpt = Annotated[
    list[str] | None, typer.Option("--sequence", help="Sequence of a KITTI dataset root (repeatable; all: every one).")
]
TopicOpt = Annotated[str | None, typer.Option(help="PointCloud2 topic of a log (default: the only one).")]
PosesTopicOpt = Annotated[
    str | None, typer.Option("--poses-topic", help="Take poses from this /tf, odometry or PoseStamped topic of a log.")
]
TimeOpt = Annotated[
    str, typer.Option("--time", help="Scan time from the message header ('header') or the log time ('log').")
]
FramesOpt = Annotated[str | None, typer.Option(help="Only scans A:B (Python slice of the scan list).")]
WorkersOpt = Annotated[int, typer.Option(help="Threads that project and write scans (0: one per core).")]
ThreadsOpt = Annotated[
    int,
    typer.Option(
        "--threads",
        help=(
            "Torch CPU threads (0: torch's default, one per core). 1 was fastest on a busy 2-core machine "
            "(docs/network.md)."
        ),
    ),
]


def stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)


def stdout_console() -> Any:
    from rich.console import Console

    return Console()


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print a one-line error to stderr and return the Exit to raise (the message as it is: brackets in it, as in
    ``sgmos-tools[peers]`` or a path, are not rich markup)."""
    from rich.markup import escape

    stderr_console().print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def guarded(fn: F) -> F:
    """Turn the library's expected errors into one line on stderr and exit code 2 (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from sgmos_tools.errors import SgmosError

        try:
            return fn(*args, **kwargs)
        except SgmosError as e:
            raise fail(str(e)) from None
        except KeyboardInterrupt:
            raise fail("interrupted; run the same command again to resume", 130) from None

    return wrapper  # type: ignore[return-value]


ExecutorOpt = Annotated[
    str,
    typer.Option("--executor", help="Where tasks run: serial (here), processes (a local pool) or ray (a Ray cluster)."),
]
RayAddressOpt = Annotated[
    str | None,
    typer.Option("--ray-address", help="Join this Ray cluster ('auto': the local one); default: start a local Ray."),
]
MaxRetriesOpt = Annotated[int, typer.Option("--max-retries", help="Runs of a task again after its worker died.")]
GpusPerTaskOpt = Annotated[
    float, typer.Option("--gpus-per-task", help="GPUs each network task asks Ray for (fractions share a GPU).")
]
ChunkOpt = Annotated[
    int | None, typer.Option("--chunk", help="Scans per segment task (default: 100 off serial, else all).")
]


@contextlib.contextmanager
def open_executor(kind: str, ray_address: str | None, max_retries: int, gpus_per_task: float) -> Iterator[Any]:
    """The pipelines' executor for the shared options, closed when the block ends (also on an error)."""
    from sgmos_tools.pipelines.executor import make_executor

    ex = make_executor(kind, ray_address=ray_address, max_retries=max_retries, gpus_per_task=gpus_per_task)
    try:
        yield ex
    finally:
        ex.close()
