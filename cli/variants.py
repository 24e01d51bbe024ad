"""`sgmos-tools variants`: every network variant by name, with its MOS inputs and parameter counts."""

from __future__ import annotations

from typing import Annotated

import typer

from .common import JsonOpt, guarded, stdout_console

SHORT = {"salsanext": "S", "rangenet": "R", None: "-"}


@guarded
def variants(
    width: Annotated[int, typer.Option(help="Module width to count parameters at (published: 32).")] = 32,
    json: JsonOpt = False,
) -> None:
    """List the variants `train --variant NAME` builds: the paper's rows and LMNet.

    Parameters are those of the whole network with every module trainable, as the paper's tables count them;
    "MOS params" is what `train --stage mos` trains; --json adds each variant's description. Free compositions:
    `--variant r0+residual+f0+fk` (inputs r0, residual, sresidual, free, f0, fk, fk-raw, f0-f1) with --scans,
    --residuals, --semantic-net, --mos-net.
    """
    from sgmos_tools.models.sgmos import variant_summary
    from sgmos_tools.models.variants import VARIANTS

    rows = [variant_summary(v, width=width) for v in VARIANTS.values()]
    if json:
        import json as _json

        typer.echo(_json.dumps(rows, indent=1))
        return
    from rich.table import Table

    table = Table(title=f"network variants (width {width}; modules semantic/MOS: S SalsaNext, R RangeNet++)")
    for col in ("variant", "MOS inputs", "channels", "modules", "params", "MOS params"):
        table.add_column(
            col, justify="right" if "params" in col or col == "channels" else "left", no_wrap=col == "variant"
        )
    for r in rows:
        inputs = "+".join(r["inputs"]) or "-"
        if r["residuals"]:
            inputs += f" (N={r['residuals']})"
        if r["scans"] != 2 and ("fk" in r["inputs"] or "fk-raw" in r["inputs"]):
            inputs += f" ({r['scans']} scans)"
        table.add_row(
            r["name"],
            inputs,
            str(r["mos_channels"]),
            f"{SHORT[r['semantic']]}/{SHORT[r['mos']]}",
            f"{r['params']:,}",
            f"{r['mos_params']:,}",
        )
    stdout_console().print(table)
