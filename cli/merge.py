"""`rsk merge OUT SOURCES...`: several saved graphs, stores or endpoints into one graph or store.

    rsk merge all.trig run1.trig run2.trig
"""
from __future__ import annotations

from pathlib import Path

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, write_output


@command
def merge(
    out: str = typer.Argument(..., help="Target: a file (.trig .nq keep clip graphs; .ttl .nt .jsonld flatten), a store directory or an endpoint."),
    sources: list[str] = typer.Argument(..., help="Saved graphs, store directories or endpoints to merge."),
) -> None:
    """Merge runs into one graph; each run has its own base IRI, so clips never collide."""
    from rsk.kb.graph.sources import merge as merge_sources

    report, data = merge_sources(out, sources)
    if data is not None:
        write_output(data, Path(out))
    typer.echo(f"{out}: {report.runs} runs, {report.clips} clips, {report.quads} quads "
               f"from {report.sources} sources", err=True)


merge.__doc__ = (merge.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
