"""`rsk view`: one self-contained HTML report of a dynamic graph (timeline, graph per moment, answers).

    rsk view examples/demo_graph.trig -o report.html
"""
from __future__ import annotations

import inspect
from pathlib import Path
from typing import Optional, Tuple

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

ViewEmit = emit_choices("ViewEmit", "html")


@command
def view(
    source: str = typer.Argument(..., help="A saved graph (.trig, .nq, .ttl), a store directory or an endpoint URL."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="The HTML file to write (one file, works offline)."),
    emit: ViewEmit = typer.Option(ViewEmit.html, "--emit", help="html: one self-contained page."),
    between: Optional[Tuple[float, float]] = typer.Option(None, "--between", help="Only the clips overlapping [A, B] seconds."),
    title: Optional[str] = typer.Option(None, "--title", help="Page title (default: the source's name)."),
    old_output: Optional[Path] = typer.Option(None, "--output", hidden=True),
) -> None:
    """Write an HTML viewer: clips with captions and confidence, the graph at each moment, attention maps."""
    from rsk.errors import UsageError
    from rsk.kb.views.viewer import build_report

    out = renamed(out, old_output, "--out", "--output")
    if out is None:
        raise UsageError("give the HTML file to write with -o/--out")
    write_output(build_report(source, title=title, between=between), out)


view.__doc__ = inspect.cleandoc(view.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
