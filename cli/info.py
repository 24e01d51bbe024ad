"""`sgmos-tools info`: what a store or a log holds."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import JsonOpt, guarded, stderr_console, stdout_console


@guarded
def info(
    path: Annotated[
        Path, typer.Argument(help="A sequence store, or a log (.mcap, ROS 2 bag, .bag) to list its topics.")
    ],
    json: JsonOpt = False,
    verify: Annotated[
        bool, typer.Option("--verify", help="Also read every file of a store and check it (as `sgmos-tools verify`).")
    ] = False,
) -> None:
    """Print a store's manifest and statistics, or a log's topics, types, counts and time range.

    [bold]Examples[/]

      sgmos-tools info stores/08
      sgmos-tools info drive.mcap --json
      sgmos-tools info stores/08 --verify
    """
    if verify:
        from .verify import report_store

        if not report_store(path, json):
            raise typer.Exit(2)
        if json:
            return
    from sgmos_tools.pipelines.info import describe

    data = describe(path)
    console = stdout_console()
    if json:
        import json as _json

        typer.echo(_json.dumps(data, indent=1, default=str))
        return
    from rich.pretty import Pretty
    from rich.table import Table

    table = Table(title=f"{data.get('kind')}: {path}", show_header=False, show_edge=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    topics = data.get("topics") if data.get("kind") != "store" else None
    for key, value in data.items():
        if key in {"kind", "warnings"} or (key == "topics" and topics is not None):
            continue
        table.add_row(key, Pretty(value) if isinstance(value, dict | list) else str(value))
    console.print(table)
    if topics is not None:  # a log: one row per topic
        t = Table(show_edge=False)
        for col in ("topic", "type", "messages"):
            t.add_column(col, justify="right" if col == "messages" else "left")
        for row in topics:
            t.add_row(row["topic"], row["type"], str(row["messages"]))
        console.print(t)
    for w in data.get("warnings", []):
        stderr_console().print(f"[yellow]warning:[/] {w}")
