"""`sgmos-tools export`: a labelled store -> MCAP / ROS 2 bag / ROS 1 bag with a Foxglove layout beside it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import FramesOpt, JsonOpt, QuietOpt, StoreArg, guarded, stderr_console


@guarded
def export(
    store: StoreArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="drive.mcap, drive.bag, or a ROS 2 bag folder name.")],
    fmt: Annotated[str, typer.Option("--format", help="mcap, ros2-bag or ros1-bag.")] = "mcap",
    labels: Annotated[
        str,
        typer.Option(help="Moving labels: auto (predictions, else ground truth), predictions, ground-truth, a folder."),
    ] = "auto",
    map_path: Annotated[
        Path | None, typer.Option("--map", help="Static map for /map (default: the map.ply `run` wrote beside it).")
    ] = None,
    no_map: Annotated[bool, typer.Option("--no-map", help="Write no /map topic.")] = False,
    frames: FramesOpt = None,
    json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Write the store's scans with per-point moving / moving_prob / label fields, /tf, /path and /map.

    A Foxglove layout (DRIVE.foxglove.json) that colours the 3D panel by `moving` is written beside the output.

    [bold]Examples[/]

      sgmos-tools export runs/sim/store --out sim-labelled.mcap
      sgmos-tools export runs/sim/store --format ros2-bag --out sim_labelled
      sgmos-tools export stores/08 --format ros1-bag --labels ground-truth --out 08.bag
    """
    from sgmos_tools.pipelines.export import export_store
    from sgmos_tools.pipelines.progress import RichProgress

    console = stderr_console()
    r = export_store(
        store,
        out,
        fmt=fmt,
        labels=labels,
        map_path=map_path,
        no_map=no_map,
        frames=frames,
        progress=RichProgress(console, disable=quiet or json),
    )
    if json:
        import json as _json

        typer.echo(_json.dumps(r.as_dict(), indent=1))
        return
    console.print(
        f"[bold]export[/] {r.out} ({r.format}): {r.scans} scans, labels {r.labels}, fields {', '.join(r.fields)}; "
        f"{r.moving_points:,} moving points; map {r.map or 'none'} ({r.map_points:,} points); {r.seconds:.1f} s"
    )
    console.print("topics: " + ", ".join(f"{k} ({v})" for k, v in r.messages.items()))
    console.print(f"Foxglove layout: {r.layout}")
    for w in r.warnings:
        console.print(f"[yellow]warning:[/] {w}")
