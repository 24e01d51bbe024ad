"""`sgmos-tools run`: raw LiDAR data to moving labels and a static map in one command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from .common import (
    ChunkOpt,
    DataSensorOpt,
    DeviceOpt,
    ExecutorOpt,
    ForceOpt,
    FramesOpt,
    GpusPerTaskOpt,
    JsonOpt,
    MaxRetriesOpt,
    PosesOpt,
    PosesTopicOpt,
    QuietOpt,
    RayAddressOpt,
    SequenceOpt,
    ThreadsOpt,
    TopicOpt,
    WorkersOpt,
    guarded,
    open_executor,
    stderr_console,
    stdout_console,
)


@guarded
def run(
    input: Annotated[
        Path,
        typer.Argument(help="KITTI sequence folder or dataset root, .mcap, ROS 2 bag, ROS 1 .bag, or a store."),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder: store/, predictions, map.ply.")],
    model: Annotated[
        Path | None, typer.Option("--model", help="SG-MOS checkpoint; without it the geometric method labels.")
    ] = None,
    method: Annotated[
        str | None,
        typer.Option(help="network (needs --model), geometric or dufomap (the peer, needs the [peers] extra)."),
    ] = None,
    sensor: DataSensorOpt = None,
    poses: PosesOpt = "auto",
    sequence: SequenceOpt = None,
    topic: TopicOpt = None,
    poses_topic: PosesTopicOpt = None,
    frames: FramesOpt = None,
    voxel: Annotated[float, typer.Option(help="Map voxel size in metres (0: raw resolution).")] = 0.1,
    dilate: Annotated[
        float,
        typer.Option(help="Also drop static-labelled points within this many metres of a moving one (0: off)."),
    ] = 0.3,
    dilate_world: Annotated[
        float,
        typer.Option(
            "--dilate-world",
            help="Also drop map points within this many metres of a point labelled moving in any scan (0: off).",
        ),
    ] = 0.05,
    no_map: Annotated[bool, typer.Option("--no-map", help="Stop after the predictions.")] = False,
    geo: Annotated[
        list[str] | None,
        typer.Option("--geo", help="Geometric-method parameter KEY=VALUE (repeatable), e.g. --geo near=15."),
    ] = None,
    residuals: Annotated[
        int, typer.Option("--residuals", help="Preprocess also caches N LMNet residual images per scan.")
    ] = 0,
    refine_poses: Annotated[
        bool,
        typer.Option(
            "--refine-poses/--no-refine-poses",
            help="Network: refine each scan-to-scan pose by point-to-plane ICP before comparing the scans.",
        ),
    ] = True,
    device: DeviceOpt = "auto",
    threads: ThreadsOpt = 1,
    workers: WorkersOpt = 0,
    force: ForceOpt = False,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
    executor: ExecutorOpt = "serial",
    ray_address: RayAddressOpt = None,
    max_retries: MaxRetriesOpt = 2,
    gpus_per_task: GpusPerTaskOpt = 0.0,
    chunk: ChunkOpt = None,
) -> None:
    """Preprocess, estimate poses, label moving points and build the static map; reruns resume.

    [bold]Examples[/]

      sgmos-tools run drive.mcap --sensor os1-64 --out runs/drive
      sgmos-tools run data/semantickitti --sequence 08 --model sgmos.pt --out runs/08
      sgmos-tools run drive.mcap --sensor os1-64 --method dufomap --out runs/drive-dufomap
      sgmos-tools run data/semantickitti --sequence all --executor ray --out runs/kitti
    """
    from sgmos_tools.detect import parse_overrides
    from sgmos_tools.pipelines.progress import RichProgress
    from sgmos_tools.pipelines.run import run_all
    from sgmos_tools.training.threads import set_threads

    set_threads(threads)

    console = stderr_console()
    geometric = parse_overrides(geo)
    with open_executor(executor, ray_address, max_retries, gpus_per_task) as ex:
        result = run_all(
            input,
            out,
            model=model,
            sensor=sensor,
            poses=poses,
            sequences=sequence,
            topic=topic,
            poses_topic=poses_topic,
            frames=frames,
            workers=workers,
            residuals=residuals,
            voxel=voxel,
            dilate=dilate,
            dilate_world=dilate_world,
            map=not no_map,
            device=device,
            force=force,
            progress=RichProgress(console, disable=quiet or json_out),
            geometric=geometric,
            executor=ex,
            chunk=chunk,
            method=method,
            refine_poses=refine_poses,
        )
    if json_out:
        typer.echo(json.dumps(result.as_dict(), indent=1))
        return
    _report(result)


def _report(result: object) -> None:
    """One table per sequence: each stage's seconds and outcome; then the files written."""
    from rich.table import Table

    console = stdout_console()
    for s in result.sequences:  # type: ignore[attr-defined]
        st = s.stage_seconds
        table = Table(title=f"run: {s.name}", show_edge=False, title_justify="left")
        table.add_column("stage")
        table.add_column("seconds", justify="right")
        table.add_column("result")
        table.add_row("preprocess + poses", f"{st.get('preprocess', 0.0):.1f}", f"{s.scans} scans, {s.points:,} points")
        table.add_row(
            f"segment ({s.method})",
            f"{st.get('segment', 0.0):.1f}",
            f"{s.moving_points:,} moving points ({100 * s.moving_fraction:.2f} %)",
        )
        if s.map_path is not None:
            pts = "?" if s.map_points is None else f"{s.map_points:,}"
            table.add_row("build-map", f"{st.get('build-map', 0.0):.1f}", f"{pts} map points")
        console.print(table)
    console.print(f"[bold]files written[/] ({result.seconds:.1f} s in all):")  # type: ignore[attr-defined]
    for f in result.files:  # type: ignore[attr-defined]
        console.print(f"  {f}", highlight=False)
    for w in result.warnings:  # type: ignore[attr-defined]
        stderr_console().print(f"[yellow]warning:[/] {w}")
