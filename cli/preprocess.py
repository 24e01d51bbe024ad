"""`sgmos-tools preprocess`: raw LiDAR data -> a sequence store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import (
    DataSensorOpt,
    ExecutorOpt,
    ForceOpt,
    FramesOpt,
    MaxRetriesOpt,
    PosesOpt,
    PosesTopicOpt,
    QuietOpt,
    RayAddressOpt,
    SequenceOpt,
    TimeOpt,
    TopicOpt,
    WorkersOpt,
    guarded,
    open_executor,
    stderr_console,
)


@guarded
def preprocess(
    input: Annotated[
        Path,
        typer.Argument(help="KITTI sequence folder or dataset root, .mcap, ROS 2 bag folder / .db3, or ROS 1 .bag."),
    ],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Store folder to write (one sub-folder per sequence when several).")
    ],
    sensor: DataSensorOpt = None,
    poses: PosesOpt = "auto",
    sequence: SequenceOpt = None,
    topic: TopicOpt = None,
    poses_topic: PosesTopicOpt = None,
    time: TimeOpt = "header",
    frames: FramesOpt = None,
    workers: WorkersOpt = 0,
    force: ForceOpt = False,
    deskew: Annotated[
        str,
        typer.Option(help="auto: deskew scans with per-point times using the dataset / log / file poses; off."),
    ] = "auto",
    drift: Annotated[
        bool, typer.Option("--drift", help="Also run KISS-ICP against the dataset poses and report its drift.")
    ] = False,
    drift_uncorrected: Annotated[
        bool,
        typer.Option("--drift-uncorrected", help="With --drift on KITTI: a second run without the 0.205 deg fix."),
    ] = False,
    residuals: Annotated[
        int,
        typer.Option(
            "--residuals", help="Also cache N LMNet residual images per scan (lmnet / residual variants read them)."
        ),
    ] = 0,
    quiet: QuietOpt = False,
    executor: ExecutorOpt = "serial",
    ray_address: RayAddressOpt = None,
    max_retries: MaxRetriesOpt = 2,
) -> None:
    """Project every scan into a range image and store it with poses, times and labels.

    [bold]Examples[/]

      sgmos-tools preprocess data/semantickitti --sequence 08 --out stores/08
      sgmos-tools preprocess drive.mcap --topic /points --sensor os1-64 --out stores/drive
      sgmos-tools preprocess data/semantickitti --sequence 08 --residuals 8 --out stores/08
    """
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.pipelines.progress import RichProgress

    console = stderr_console()
    with open_executor(executor, ray_address, max_retries, 0.0) as ex:
        results = preprocess_input(
            input,
            out,
            sensor=sensor,
            poses=poses,
            sequences=sequence,
            topic=topic,
            poses_topic=poses_topic,
            time_source=time,
            frames=frames,
            workers=workers,
            force=force,
            deskew=deskew,
            report_drift=drift,
            drift_uncorrected=drift_uncorrected,
            residuals=residuals,
            progress=RichProgress(console, disable=quiet),
            executor=ex,
        )
    from rich.table import Table

    table = Table(title="preprocess", show_edge=False)
    for col in ("store", "scans", "points", "resumed", "poses", "seconds", "scans/s"):
        table.add_column(col, justify="right" if col not in {"store", "poses"} else "left")
    for r in results:
        table.add_row(
            str(r.store.root),
            str(r.scans),
            f"{r.points:,}",
            str(r.skipped),
            r.poses_source,
            f"{r.seconds:.1f}",
            f"{r.scans / max(r.seconds, 1e-9):.1f}",
        )
    console.print(table)
    for r in results:
        for key, d in r.drift.items():
            console.print(
                f"{r.store.root.name}: {key} drift against dataset poses: mean {d['mean_m']:.3f} m, "
                f"final {d['final_m']:.3f} m over {d['path_length_m']:.1f} m ({d['final_percent']:.2f} %), "
                f"{d['per_frame_m']:.4f} m/frame"
            )
        for w in r.warnings:
            console.print(f"[yellow]warning:[/] {w}")
