"""The `sgmos-tools` Typer app. Commands live one per module and import heavy libraries only when run."""

from __future__ import annotations

from typing import Annotated

import typer

from . import build_map, evaluate, evaluate_map, import_weights, info, preprocess, render, run, segment, simulate, train
from . import export as export_cmd
from . import variants as variants_cmd
from . import verify as verify_cmd

app = typer.Typer(
    name="sgmos-tools",
    help=(
        "LiDAR logs in, moving objects labelled, ghost-free static maps out.\n\n"
        "Typical flow: [bold]preprocess[/] a KITTI folder or ROS 2 log into a store, [bold]segment[/] it, "
        "[bold]build-map --drop-moving[/]."
    ),
    rich_markup_mode="rich",
    no_args_is_help=True,
    add_completion=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    pretty_exceptions_enable=False,
)

# Panels group the commands in --help.
DATA, MODEL, MAP = "Data", "Segmentation", "Maps"

app.command("preprocess", rich_help_panel=DATA)(preprocess.preprocess)
app.command("info", rich_help_panel=DATA)(info.info)
app.command("verify", rich_help_panel=DATA)(verify_cmd.verify)
app.command("simulate", rich_help_panel=DATA)(simulate.simulate)
app.command("render", rich_help_panel=DATA)(render.render)
app.command("build-map", rich_help_panel=MAP)(build_map.build_map)
app.command("evaluate-map", rich_help_panel=MAP)(evaluate_map.evaluate_map)
app.command("segment", rich_help_panel=MODEL)(segment.segment)
app.command("train", rich_help_panel=MODEL)(train.train)
app.command("evaluate", rich_help_panel=MODEL)(evaluate.evaluate)
app.command("import-weights", rich_help_panel=MODEL)(import_weights.import_weights)
app.command("variants", rich_help_panel=MODEL)(variants_cmd.variants)
app.command("run", rich_help_panel=DATA)(run.run)
app.command("export", rich_help_panel=MAP)(export_cmd.export)


def _version(value: bool) -> None:
    if value:
        from sgmos_tools import __version__

        typer.echo(f"sgmos-tools {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version and exit.")
    ] = False,
) -> None:
    """LiDAR preprocessing, semantics-guided moving object segmentation and map cleaning."""


def main() -> None:
    app()


if __name__ == "__main__":
    main()
