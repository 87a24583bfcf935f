"""`rsk info SOURCE`: runs, clips, time span, entities and triple counts of a dynamic graph.

    rsk info run.trig --emit json
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

InfoEmit = emit_choices("InfoEmit", "text", "json")


@command
def info(
    source: str = typer.Argument(..., help="Saved graph, store directory or http(s) endpoint."),
    emit: Optional[InfoEmit] = typer.Option(None, "--emit", help="text (default) or json."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_format: Optional[InfoEmit] = typer.Option(None, "--format", hidden=True),
) -> None:
    """Summarise a dynamic graph: runs, clips, time span, events, entities, quads."""
    from rsk.kb.graph.sources import describe
    from rsk.kb.graph.store import open_store

    emit = renamed(emit, old_format, "--emit", "--format", default=InfoEmit.text)
    store = open_store(source, read_only=True)
    recovery = getattr(store, "recovery", None)
    if recovery is not None and (recovery.bodies or recovery.rejected):
        typer.echo(f"rsk: note: {source}: loaded {recovery.bodies} clip(s) an interrupted writer left in "
                   f"its clip log" + (f"; kept aside, not loaded: {'; '.join(recovery.rejected)}"
                                      if recovery.rejected else ""), err=True)
    try:
        summary = describe(store, source)
    finally:
        store.close()
    write_output(summary.to_json() + "\n" if emit.value == "json" else summary.to_text(), out)


info.__doc__ = (info.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
