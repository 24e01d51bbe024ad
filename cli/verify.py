"""`sgmos-tools verify`: read every file of a store and say which are damaged or missing, and how to rebuild them."""

from __future__ import annotations

from typing import Any

import typer

from .common import JsonOpt, StoreArg, guarded, stderr_console


def report_store(store: Any, json: bool) -> bool:
    """Verify ``store`` and print the report (one line per damaged file, or JSON); True when it is whole."""
    from sgmos_tools.store.verify import verify_store

    report = verify_store(store)
    if json:
        import json as _json

        typer.echo(_json.dumps(report.as_dict(), indent=1))
        return report.ok
    for d in report.damage:
        typer.echo(d.line())
    err = stderr_console()
    for note in report.notes:
        err.print(f"[yellow]note:[/] {note}", highlight=False, soft_wrap=True)
    if report.ok:
        err.print(f"verify: {store} is whole ({report.files} files checked)", highlight=False, soft_wrap=True)
    else:
        err.print(
            f"verify: {len(report.damage)} damaged or missing file(s) in {store} ({report.files} checked)",
            highlight=False,
            soft_wrap=True,
        )
    return report.ok


@guarded
def verify(store: StoreArg, json: JsonOpt = False) -> None:
    """Read every file a store's manifest promises and check shapes, dtypes, point counts and the digests recorded
    when they were written; one line per damaged or missing file with the command that rebuilds it.

    Exit status 0 when the store is whole, 2 otherwise.

    [bold]Examples[/]

      sgmos-tools verify stores/08
      sgmos-tools verify stores/08 --json
    """
    if not report_store(store, json):
        raise typer.Exit(2)
