"""`rsk merge OUT SOURCES...`: several saved graphs, stores or endpoints into one graph or store.

    rsk merge all.trig run1.trig run2.trig
"""
from __future__ import annotations

from pathlib import Path

import typer

from rsk.cli.common import EXIT_CODES_HELP, check_writable, command, write_output


@command
def merge(
    out: str = typer.Argument(..., help="Target: a file (.trig .nq keep clip graphs; .ttl .nt .jsonld flatten), a store directory or an endpoint."),
    sources: list[str] = typer.Argument(..., help="Saved graphs, store directories or endpoints to merge."),
) -> None:
    """Merge runs into one graph; each run has its own base IRI, so clips never collide.

    A run OUT already holds is skipped (merging a run twice adds nothing). Every SOURCE is opened
    before anything is written: a missing or broken one leaves OUT as it was. A new store folder is
    built beside OUT and renamed into place when complete.
    """
    from rsk.kb.graph.sources import merge as merge_sources

    from rsk.kb.graph.sources import FORMATS
    from rsk.kb.graph.store import is_url

    if not is_url(out) and Path(out).suffix.lstrip(".").lower() in FORMATS:  # a file: writable before any work
        check_writable(Path(out), "OUT")
    report, data = merge_sources(out, sources)
    if data is not None:
        write_output(data, Path(out))
    for run in report.skipped:
        typer.echo(f"rsk: note: {run}: already in {out}, not copied again", err=True)
    typer.echo(f"{out}: {report.runs} runs, {report.clips} clips, {report.quads} quads "
               f"from {report.sources} sources", err=True)


merge.__doc__ = (merge.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
