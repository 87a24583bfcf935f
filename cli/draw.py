"""`rsk draw`: the dynamic graph at a time or over a window, as SVG, PNG or DOT through Graphviz.

    rsk draw examples/demo_graph.trig --between 0 10 -o graph.svg
"""
from __future__ import annotations

import inspect
from enum import Enum
from pathlib import Path
from typing import Optional, Tuple

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

DrawEmit = emit_choices("DrawEmit", "svg", "png", "dot")


class Layout(str, Enum):
    dot = "dot"
    sfdp = "sfdp"


@command
def draw(
    source: str = typer.Argument(..., help="A saved graph (.trig, .nq, .ttl), a store directory or an endpoint URL."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="FILE.svg, FILE.png or FILE.dot; DOT on stdout if absent."),
    emit: Optional[DrawEmit] = typer.Option(None, "--emit", help="svg, png or dot (default: from --out's suffix, else dot)."),
    at: Optional[float] = typer.Option(None, "--at", help="Draw the clips that cover this time (seconds)."),
    between: Optional[Tuple[float, float]] = typer.Option(None, "--between", help="Draw the clips overlapping [A, B] seconds."),
    layout: Layout = typer.Option(Layout.dot, "--layout", help="dot (layered) or sfdp (force-directed, for big windows)."),
    ontology: bool = typer.Option(True, "--ontology/--no-ontology", help="Also draw the entities' classes and their axioms."),
    old_output: Optional[Path] = typer.Option(None, "--output", hidden=True),
) -> None:
    """Draw the dynamic knowledge graph at a moment or over a window, through Graphviz.

    Manipulators, objects, substances, actions and classes differ in shape and colour; each
    distinct edge is drawn once with its clip count and time span. The format is --emit, else
    the output file's suffix: .svg, .png or .dot.
    """
    from rsk.kb.views.draw import draw as draw_graph

    out = renamed(out, old_output, "--out", "--output")
    fmt = emit.value if emit is not None else out.suffix.lower().lstrip(".") if out is not None else "dot"
    data = draw_graph(source, at=at, between=between, layout=layout.value, fmt=fmt, ontology=ontology)
    write_output(data if fmt != "dot" or out is not None else data.decode(), out)


draw.__doc__ = inspect.cleandoc(draw.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
