"""`sgmos-tools evaluate-map`: SA / DA / AA of a map against a store's ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import (
    ExecutorOpt,
    JsonOpt,
    MaxRetriesOpt,
    QuietOpt,
    RayAddressOpt,
    guarded,
    open_executor,
    stderr_console,
    stdout_console,
)


@guarded
def evaluate_map(
    map_path: Annotated[Path, typer.Argument(metavar="MAP", help="A .pcd or .ply map (e.g. from build-map).")],
    gt: Annotated[
        Path | None, typer.Option("--gt", help="The store with ground-truth labels the map was built from.")
    ] = None,
    gt_cloud: Annotated[
        Path | None,
        typer.Option("--gt-cloud", help="A DynamicMap_Benchmark gt_cloud.pcd: score by the benchmark's own rule."),
    ] = None,
    export_gt: Annotated[
        Path | None,
        typer.Option("--export-gt", help="With --gt-cloud: write the labelled GT (the benchmark's *_exportGT.pcd)."),
    ] = None,
    frames: Annotated[
        str | None, typer.Option(help="Ground-truth scans A:B (default: those the map was built from).")
    ] = None,
    min_range: Annotated[
        float | None, typer.Option(help="Ignore GT points nearer than this (default: the build's).")
    ] = None,
    max_range: Annotated[
        float | None, typer.Option(help="Ignore GT points farther than this (default: the build's).")
    ] = None,
    radius: Annotated[float, typer.Option(help="A GT point is kept when the map has a point this near (m).")] = 0.05,
    json: JsonOpt = False,
    quiet: QuietOpt = False,
    executor: ExecutorOpt = "serial",
    ray_address: RayAddressOpt = None,
    max_retries: MaxRetriesOpt = 2,
) -> None:
    """Score a map the way the KTH dynamic-points-removal benchmark does: SA, DA, AA, ghosts left, size.

    [bold]Examples[/]

      sgmos-tools evaluate-map map.pcd --gt stores/08
      sgmos-tools evaluate-map map-raw.ply --gt stores/08 --json
      sgmos-tools evaluate-map scene/sgmos_output.pcd --gt-cloud scene/gt_cloud.pcd     # DynamicMap_Benchmark
    """
    from sgmos_tools.errors import ConfigError
    from sgmos_tools.pipelines.evaluate_map import evaluate_map as run
    from sgmos_tools.pipelines.executor import run_one
    from sgmos_tools.pipelines.progress import RichProgress

    if radius <= 0:
        raise ConfigError(f"--radius must be positive, got {radius}")
    if (gt is None) == (gt_cloud is None):
        raise ConfigError("give exactly one of --gt STORE and --gt-cloud gt_cloud.pcd")
    if gt_cloud is not None:
        from sgmos_tools.pipelines.evaluate_map import evaluate_gt_cloud

        res = evaluate_gt_cloud(map_path, gt_cloud, radius=radius, export_gt=export_gt)
        if json:
            import json as _json

            typer.echo(_json.dumps(res, indent=1))
            return

        def fmt(v: float | None) -> str:
            return "n/a" if v is None else f"{v:.2f} %"

        stdout_console().print(
            f"evaluate-map {map_path} against {gt_cloud} ({res['rule']}):\n"
            f"  SA {fmt(res['SA'])} ({res['static_kept']:,} / {res['static_points']:,} static kept)\n"
            f"  DA {fmt(res['DA'])} ({res['dynamic_removed']:,} / {res['dynamic_points']:,} dynamic removed)\n"
            f"  AA {fmt(res['AA'])}  HA {fmt(res['HA'])}  map {res['map_points']:,} points",
            highlight=False,
        )
        return
    assert gt is not None
    with open_executor(executor, ray_address, max_retries, 0.0) as ex:
        res = run_one(ex, "evaluate-map", run, map_path, gt, frames=frames, min_range=min_range,
                      max_range=max_range, radius=radius,
                      progress=RichProgress(stderr_console(), disable=quiet or json))  # fmt: skip
    if json:
        import json as _json

        typer.echo(_json.dumps(res, indent=1))
        return
    from rich.table import Table

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.2f} %"

    table = Table(title=f"evaluate-map: {map_path}", show_header=False, show_edge=False)
    table.add_column("key", style="bold")
    table.add_column("value", justify="right")
    rows = [
        ("SA (static kept)", f"{pct(res['SA'])}  ({res['static_kept']:,} / {res['static_points']:,})"),
        (
            "DA (dynamic removed)",
            f"{pct(res['DA'])}  ({res['dynamic_points'] - res['dynamic_kept']:,} / {res['dynamic_points']:,})",
        ),
        ("DA_nn (map points credited to their nearest GT point)", pct(res["DA_nn"])),
        ("AA", pct(res["AA"])),
        ("HA", pct(res["HA"])),
        ("ghost GT points left", f"{res['ghost_points']:,}"),
        ("map points whose nearest GT point is moving", f"{res['ghost_map_points']:,}"),
        ("map", f"{res['map_points']:,} points, {res['map_bytes'] / 1e6:.2f} MB"),
        ("scans", f"{res['frames'][0]}:{res['frames'][1]}, radius {res['radius_m']} m"),
    ]
    for k, v in rows:
        table.add_row(k, v)
    stdout_console().print(table)
