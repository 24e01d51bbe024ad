"""`sgmos-tools build-map`: a store's scans -> a static map without the points labelled moving."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import (
    ExecutorOpt,
    FramesOpt,
    JsonOpt,
    MaxRetriesOpt,
    QuietOpt,
    RayAddressOpt,
    StoreArg,
    guarded,
    open_executor,
    stderr_console,
)


@guarded
def build_map(
    store: StoreArg,
    drop_moving: Annotated[
        bool, typer.Option("--drop-moving", help="Leave out the points labelled moving (without it: every point).")
    ] = False,
    labels: Annotated[
        str,
        typer.Option(help="Moving labels: predictions (the store's, from `segment`), ground-truth, or a folder."),
    ] = "predictions",
    voxel: Annotated[
        float, typer.Option(help="Voxel size in metres of the fixed-origin map grid; 0 keeps every point (raw).")
    ] = 0.1,
    out: Annotated[Path, typer.Option("--out", "-o", help="Map file to write: .pcd (binary) or .ply.")] = Path(
        "map.pcd"
    ),
    min_range: Annotated[
        float | None, typer.Option(help="Ignore points nearer than this (m), e.g. the ego car.")
    ] = None,
    max_range: Annotated[float | None, typer.Option(help="Ignore points farther than this (m).")] = None,
    frames: FramesOpt = None,
    dynamic_out: Annotated[
        Path | None,
        typer.Option("--dynamic-out", help="Also write the removed points as their own .pcd/.ply, coloured by class."),
    ] = None,
    dilate: Annotated[
        float, typer.Option(help="Also remove static-labelled points within this many metres of a moving point.")
    ] = 0.0,
    dilate_world: Annotated[
        float,
        typer.Option(
            "--dilate-world",
            help="Also remove map points within this many metres of a point labelled moving in any scan (world frame).",
        ),
    ] = 0.0,
    movable_only: Annotated[
        bool,
        typer.Option(
            "--movable-only", help="Drop a moving point only when its semantic class can move (car, person, ...)."
        ),
    ] = False,
    semantics: Annotated[
        str | None,
        typer.Option(help="Semantic labels for --movable-only: ground-truth or a folder (default: --labels's own)."),
    ] = None,
    vote: Annotated[
        float | None,
        typer.Option(help="Decide per voxel: keep a voxel iff its share of static sightings over scans exceeds this."),
    ] = None,
    vote_voxel: Annotated[float | None, typer.Option(help="Voxel of the vote with --voxel 0 (default 0.1 m).")] = None,
    preview: Annotated[
        Path | None, typer.Option(help="Write a bird's-eye PNG: static points by height, removed points red.")
    ] = None,
    attributes: Annotated[
        bool,
        typer.Option(
            "--attributes",
            help="Per map point: scans_seen (scans that saw its voxel) and moving_share (share that called it moving).",
        ),
    ] = False,
    json: JsonOpt = False,
    quiet: QuietOpt = False,
    executor: ExecutorOpt = "serial",
    ray_address: RayAddressOpt = None,
    max_retries: MaxRetriesOpt = 2,
) -> None:
    """Move every scan into the world frame by its pose, drop the moving points, and write a voxelised map.

    [bold]Examples[/]

      sgmos-tools build-map stores/08 --drop-moving --out map.pcd --preview map.png
      sgmos-tools build-map stores/08 --drop-moving --labels ground-truth --voxel 0 --out map-raw.ply
      sgmos-tools build-map stores/08 --drop-moving --dilate 0.2 --vote 0.5 --dynamic-out removed.pcd
    """
    from sgmos_tools.pipelines.build_map import build_map as run
    from sgmos_tools.pipelines.executor import run_one
    from sgmos_tools.pipelines.progress import RichProgress

    console = stderr_console()
    with open_executor(executor, ray_address, max_retries, 0.0) as ex:
        r = run_one(
            ex,
            "build-map",
            run,
            store,
            out,
            labels=labels,
            voxel=voxel,
            drop_moving=drop_moving,
            min_range=min_range,
            max_range=max_range,
            frames=frames,
            dynamic_out=dynamic_out,
            dilate=dilate,
            dilate_world=dilate_world,
            movable_only=movable_only,
            semantics=semantics,
            vote=vote,
            vote_voxel=vote_voxel,
            preview=preview,
            attributes=attributes,
            progress=RichProgress(console, disable=quiet or json),
        )
    if json:
        import json as _json

        typer.echo(_json.dumps(r.as_dict(), indent=1))
        return
    from rich.table import Table

    table = Table(title="build-map", show_header=False, show_edge=False)
    table.add_column("key", style="bold")
    table.add_column("value", justify="right")
    rows = [
        ("scans", f"{r.scans} ({r.scans_per_second:.1f} scans/s, {r.seconds:.1f} s)"),
        ("labels", r.labels),
        ("points used", f"{r.points_used:,} of {r.points_read:,}"),
        ("points labelled moving", f"{r.points_moving:,}"),
        ("  of them by --dilate", f"{r.points_dilated:,}"),
        ("map points removed by --dilate-world", f"{r.points_dilated_world:,}"),
        ("moving points spared (--movable-only)", f"{r.points_spared:,}"),
        ("map", f"{r.out} ({r.map_points:,} {'points' if r.voxel == 0 else f'voxels of {r.voxel} m'})"),
    ]
    if r.dynamic_out:
        rows.append(("removed", f"{r.dynamic_out} ({r.removed_points:,})"))
    if r.preview:
        rows.append(("preview", str(r.preview)))
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    if not drop_moving:
        console.print("[yellow]note:[/] without --drop-moving the map keeps every point, moving ones included")
    for w in r.warnings:
        console.print(f"[yellow]warning:[/] {w}")
