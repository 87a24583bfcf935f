"""`rsk info SOURCE`: runs, clips, time span, entities and triple counts of a dynamic graph.

    rsk info run.trig --format json
"""
from __future__ import annotations

from enum import Enum

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, write_output


class InfoFormat(str, Enum):
    text = "text"
    json = "json"


@command
def info(
    source: str = typer.Argument(..., help="Saved graph, store directory or http(s) endpoint."),
    fmt: InfoFormat = typer.Option(InfoFormat.text, "--format", help="text or json."),
) -> None:
    """Summarise a dynamic graph: runs, clips, time span, events, entities, quads."""
    from rsk.kb.graph.sources import describe, load_source

    store = load_source(source)
    recovery = getattr(store, "recovery", None)
    if recovery is not None and (recovery.bodies or recovery.rejected):
        typer.echo(f"rsk: note: {source}: loaded {recovery.bodies} clip(s) an interrupted writer left in "
                   f"its clip log" + (f"; kept aside, not loaded: {'; '.join(recovery.rejected)}"
                                      if recovery.rejected else ""), err=True)
    try:
        summary = describe(store, source)
    finally:
        store.close()
    write_output(summary.to_json() + "\n" if fmt is InfoFormat.json else summary.to_text(), None)


info.__doc__ = (info.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
