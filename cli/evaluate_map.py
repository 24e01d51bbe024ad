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
    gt: Annotated[Path, typer.Option("--gt", help="The store with ground-truth labels the map was built from.")],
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
    """
    from sgmos_tools.pipelines.evaluate_map import evaluate_map as run
    from sgmos_tools.pipelines.executor import run_one
    from sgmos_tools.pipelines.progress import RichProgress

    from sgmos_tools.errors import ConfigError

    if radius <= 0:
        raise ConfigError(f"--radius must be positive, got {radius}")
    ex = open_executor(executor, ray_address, max_retries, 0.0)
    try:
        res = run_one(ex, "evaluate-map", run, map_path, gt, frames=frames, min_range=min_range,
                      max_range=max_range, radius=radius,
                      progress=RichProgress(stderr_console(), disable=quiet or json))  # fmt: skip
    finally:
        ex.close()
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
