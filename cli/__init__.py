"""The `sgmos-tools` command line (installed as ``sgmos_tools.cli``): thin Typer commands over pipelines."""
