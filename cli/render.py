"""`sgmos-tools render`: headless PNG pictures of a store."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import StoreArg, guarded, stderr_console


@guarded
def render(
    store: StoreArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG file to write.")],
    frame: Annotated[int | None, typer.Option(help="Scan to draw (range image and labels); default 0.")] = None,
    bev: Annotated[bool, typer.Option("--bev", help="Bird's-eye view of the sequence instead of one scan.")] = False,
    labels: Annotated[
        str,
        typer.Option(help="auto, ground-truth, predictions, none, or a predictions folder."),
    ] = "auto",
    frames: Annotated[str | None, typer.Option(help="With --bev: only scans A:B.")] = None,
    step: Annotated[int, typer.Option(help="With --bev: every STEP-th scan.")] = 1,
    width: Annotated[int, typer.Option(help="Width in pixels of a range-image picture.")] = 1024,
    size: Annotated[int, typer.Option(help="Side in pixels of a bird's-eye view.")] = 900,
) -> None:
    """Draw a scan's range image with its labels, or a bird's-eye view with moving points in colour.

    [bold]Examples[/]

      sgmos-tools render stores/sim --frame 10 --out frame.png
      sgmos-tools render stores/sim --bev --out bev.png --labels predictions
    """
    from sgmos_tools.pipelines.render import render as run

    r = run(store, out, frame=frame, bev=bev, labels=labels, frames=frames, step=step, width=width, size=size)
    stderr_console().print(
        f"wrote {r['out']} ({r['size'][0]}x{r['size'][1]}, {r['bytes'] / 1024:.0f} KiB, labels: {r['labels']})",
        highlight=False,
        soft_wrap=True,
    )
