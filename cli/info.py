"""`rsk info SOURCE`: runs, clips, time span, entities and triple counts of a dynamic graph.

    rsk info run.trig --emit json
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, check_writable, command, emit_choices, renamed, write_output

InfoEmit = emit_choices("InfoEmit", "text", "json")


@command
def info(
    source: str = typer.Argument(..., help="Saved graph, store directory or http(s) endpoint."),
    emit: Optional[InfoEmit] = typer.Option(None, "--emit", help="text (default) or json."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_format: Optional[InfoEmit] = typer.Option(None, "--format", hidden=True),
    repair: bool = typer.Option(False, "--repair", help="Move a store's set-aside clip-log records out of it, "
                                "into STORE.set-aside.trig beside it (nothing is deleted)."),
) -> None:
    """Summarise a dynamic graph: runs, clips, time span, events, entities, quads.

    A store that could not load some records of a killed writer's clip log says so on every open;
    --repair moves those records out (to read and fix by hand), and the notes stop.
    """
    from rsk.kb.graph.sources import describe
    from rsk.kb.graph.store import open_store

    emit = renamed(emit, old_format, "--emit", "--format", default=InfoEmit.text)
    check_writable(out)
    if repair:
        from rsk.errors import UsageError
        from rsk.kb.graph.cliplog import repair as repair_store

        if not Path(source).is_dir():
            raise UsageError(f"--repair: {source} is not a store folder")
        done = repair_store(Path(source))
        typer.echo(f"{source}: moved {done.records} set-aside record(s) to {done.moved_to}" if done.moved_to
                   else f"{source}: nothing set aside", err=True)
    store = open_store(source, read_only=True)
    if store.recovered_clips:
        typer.echo(f"rsk: note: {source}: loaded {store.recovered_clips} clip(s) an interrupted writer left in "
                   "its clip log", err=True)
    try:
        summary = describe(store, source)
    finally:
        store.close()
    write_output(summary.to_json() + "\n" if emit.value == "json" else summary.to_text(), out)


info.__doc__ = (info.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
