"""`sgmos-tools import-weights`: published SalsaNext semantic weights -> an SG-MOS checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import ForceOpt, JsonOpt, OptionalSensorOpt, ThreadsOpt, guarded, stdout_console


@guarded
def import_weights(
    src: Annotated[
        Path, typer.Argument(help="SalsaNext weights (.pth / the published 'SalsaNext' file): a state_dict.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Checkpoint to write (.pt).")],
    sensor: OptionalSensorOpt = None,
    scans: Annotated[
        int | None, typer.Option("--scans", help="Scans the MOS module takes (default 2, or the --mos module's).")
    ] = None,
    mos: Annotated[
        Path | None,
        typer.Option("--mos", help="Take the MOS module from this sgmos-tools checkpoint or SalsaNext state_dict."),
    ] = None,
    width: Annotated[
        int | None, typer.Option("--width", help="Width of a fresh MOS module (default: the semantic one's).")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of a fresh MOS module's initial weights.")] = 0,
    variant: Annotated[
        str | None,
        typer.Option("--variant", help="Network variant to build around the weights (default sgmos; see `variants`)."),
    ] = None,
    threads: ThreadsOpt = 1,
    force: ForceOpt = False,
    json: JsonOpt = False,
) -> None:
    """Put a published SalsaNext semantic model (5 inputs, 20 classes) into an SG-MOS checkpoint, or LiDAR-MOS's
    LMNet weights (SalsaNext, 5 + N inputs, 3 classes: model_salsanext_residual_N) into an lmnet checkpoint.

    The file is untrusted input: weights only, a file that would run code is refused; 'module.' prefixes go.

    Without --mos the MOS module is freshly initialised: train it with `sgmos-tools train --init ckpt.pt`.

    [bold]Examples[/]

      sgmos-tools import-weights SalsaNext.pth --out semantic-only.pt
      sgmos-tools import-weights SalsaNext.pth --mos trained.pt --out ckpt.pt
      sgmos-tools import-weights model_salsanext_residual_8/SalsaNext_valid_best --out lmnet8.pt
    """
    from sgmos_tools.pipelines.import_weights import import_weights as run
    from sgmos_tools.training.threads import set_threads

    set_threads(threads)

    r = run(src, out, sensor=sensor, n_scans=scans, mos=mos, mos_width=width, seed=seed, force=force, variant=variant)
    data = {
        "out": str(r.out),
        "semantic_keys": r.semantic_keys,
        "semantic_width": r.semantic_width,
        "mos": r.mos,
        "n_scans": r.n_scans,
        "sensor": r.sensor,
        "variant": r.variant,
    }
    if json:
        import json as _json

        typer.echo(_json.dumps(data, indent=1))
        return
    if r.variant == "lmnet":
        stdout_console().print(f"wrote [bold]{r.out}[/]: lmnet, MOS module from {r.mos}", highlight=False)
        return
    stdout_console().print(
        f"wrote [bold]{r.out}[/] ({r.variant}): semantic module from {src} ({r.semantic_keys} tensors, "
        f"width {r.semantic_width}), "
        f"MOS module {r.mos}, {r.n_scans} scans, sensor {r.sensor}",
        highlight=False,
    )
