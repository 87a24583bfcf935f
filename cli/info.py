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
    repair: bool = typer.Option(False, "--repair", help="Move a store's set-aside clip-log records out of it, "
                                "into STORE.set-aside.trig beside it (nothing is deleted)."),
) -> None:
    """Summarise a dynamic graph: runs, clips, time span, events, entities, quads.

    A store that could not load some records of a killed writer's clip log says so on every open;
    --repair moves those records out (to read and fix by hand), and the notes stop.
    """
    from pathlib import Path

    from rsk.kb.graph.sources import describe, load_source

    if repair:
        from rsk.errors import UsageError
        from rsk.kb.graph.clip_log_recovery import repair as repair_store

        if not Path(source).is_dir():
            raise UsageError(f"--repair: {source} is not a store folder")
        done = repair_store(Path(source))
        typer.echo(f"{source}: moved {done.records} set-aside record(s) to {done.moved_to}" if done.moved_to
                   else f"{source}: nothing set aside", err=True)
    store = load_source(source)
    recovery = getattr(store, "recovery", None)
    if recovery is not None and recovery.bodies:
        typer.echo(f"rsk: note: {source}: loaded {recovery.bodies} clip(s) an interrupted writer left in "
                   "its clip log", err=True)
    try:
        summary = describe(store, source)
    finally:
        store.close()
    write_output(summary.to_json() + "\n" if fmt is InfoFormat.json else summary.to_text(), None)


info.__doc__ = (info.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
