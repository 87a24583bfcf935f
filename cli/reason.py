"""`rsk reason`: HermiT over the bundled ontology or the given OWL files.

    rsk reason --ontology ontology/robot_semantics.owl --ontology ontology/bridges/soma.owl
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

ReasonEmit = emit_choices("ReasonEmit", "text", "json")


@command
def reason(
    ontology: Optional[List[Path]] = typer.Option(
        None, "--ontology", help="OWL file to reason over (repeat to reason over several together); "
        "default: the bundled robot_semantics ontology."),
    emit: Optional[ReasonEmit] = typer.Option(None, "--emit", help="text (default) or json."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    show_inferred: bool = typer.Option(False, "--show-inferred", help="List the inferred subsumptions."),
    timeout: float = typer.Option(120.0, "--timeout", min=1.0, help="Seconds before HermiT is stopped."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Run HermiT even when a cached result exists."),
    old_format: Optional[ReasonEmit] = typer.Option(None, "--format", "-f", hidden=True),
) -> None:
    """Check consistency and coherence with HermiT; results are cached by the inputs' content."""
    from rsk.cli.launch import render_text
    from rsk.kb.ontology.reasoner import check

    emit = renamed(emit, old_format, "--emit", "--format/-f", default=ReasonEmit.text)
    report = check(list(ontology) if ontology else None, timeout=timeout, use_cache=not no_cache)
    text = json.dumps(report.to_dict(), indent=2) if emit.value == "json" else render_text(report, show_inferred)
    write_output(text + "\n", out)
    raise typer.Exit(0 if report.ok else 1)


reason.__doc__ = (reason.__doc__ or "") + "\n\n" + EXIT_CODES_HELP

