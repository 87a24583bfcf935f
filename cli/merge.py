"""`rsk merge SOURCES... -o OUT`: several saved graphs, stores or endpoints into one graph or store.

    rsk merge run1.trig run2.trig -o all.trig
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, deprecated, emit_choices, write_output

MergeEmit = emit_choices("MergeEmit", "trig", "nquads", "ttl", "nt", "json-ld")


@command
def merge(
    sources: list[str] = typer.Argument(..., help="Saved graphs, store directories or endpoints to merge."),
    out: Optional[str] = typer.Option(None, "-o", "--out", help="Target: a file (.trig .nq keep clip graphs; .ttl .nt .jsonld flatten), a store directory or an endpoint."),
    emit: Optional[MergeEmit] = typer.Option(None, "--emit", help="Format of a target file (default: from its suffix)."),
) -> None:
    """Merge runs into one graph; each run has its own base IRI, so clips never collide.

    The old form `rsk merge OUT SOURCES...` (target first, no -o) still works for one release.
    """
    from rsk.errors import UsageError
    from rsk.kb.graph.sources import merge as merge_sources

    if out is None:
        if len(sources) < 2:
            raise UsageError("give the target with -o/--out: rsk merge SOURCES... -o OUT")
        deprecated("`rsk merge OUT SOURCES...`", "`rsk merge SOURCES... -o OUT`")
        out, sources = sources[0], sources[1:]
    report, data = merge_sources(out, sources, emit.value if emit else None)
    if data is not None:
        write_output(data, Path(out))
    typer.echo(f"{out}: {report.runs} runs, {report.clips} clips, {report.quads} quads "
               f"from {report.sources} sources", err=True)


merge.__doc__ = (merge.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
