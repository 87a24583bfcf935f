"""`rsk report`: lint an ontology like ROBOT's report (labels, comments, metadata, domains, types).

    rsk report --ontology ontology/robot_semantics.owl --fail-on warn --format tsv
"""
from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command


class ReportFormat(str, Enum):
    text = "text"
    json = "json"
    tsv = "tsv"


class FailOn(str, Enum):
    error = "error"
    warn = "warn"


@command
def report(
    ontology: Optional[Path] = typer.Option(
        None, "--ontology", help="OWL file to lint; default: the bundled robot_semantics ontology."),
    fail_on: FailOn = typer.Option(FailOn.error, "--fail-on", help="Exit 1 when a problem of this "
                                   "severity or worse is found."),
    format: ReportFormat = typer.Option(ReportFormat.text, "--format", "-f", help="Output format."),
) -> None:
    """Report missing labels and comments, duplicate labels, root classes, missing ontology
    metadata, properties without domain or range, and individuals without a type."""
    from rsk.kb.ontology.lint import lint
    from rsk.kb.ontology.knowledge import load_graph

    result = lint(load_graph(ontology))
    if format is ReportFormat.json:
        typer.echo(json.dumps(result.to_dict(), indent=2))
    elif format is ReportFormat.tsv:
        rows = [["Level", "Rule Name", "Subject", "Message"]] + [p.as_row() for p in result.problems]
        typer.echo("\n".join("\t".join(row) for row in rows))
    else:
        lines = [f"{p.severity.value.upper():5} {p.check}: {p.message}" for p in result.problems]
        c = result.counts
        lines.append(f"{result.entities} entities checked: {c['error']} errors, {c['warn']} warnings, "
                     f"{c['info']} infos")
        typer.echo("\n".join(lines))
    raise typer.Exit(1 if result.fails(fail_on.value) else 0)


report.__doc__ = (report.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
