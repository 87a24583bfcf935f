"""`rsk report`: lint an ontology like ROBOT's report (labels, comments, metadata, domains, types).

    rsk report --ontology ontology/robot_semantics.owl --fail-on warn --emit tsv
"""
from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

LintEmit = emit_choices("LintEmit", "text", "json", "tsv")


class FailOn(str, Enum):
    error = "error"
    warn = "warn"


@command
def report(
    ontology: Optional[Path] = typer.Option(
        None, "--ontology", help="OWL file to lint; default: the bundled robot_semantics ontology."),
    fail_on: FailOn = typer.Option(FailOn.error, "--fail-on", help="Exit 1 when a problem of this "
                                   "severity or worse is found."),
    emit: Optional[LintEmit] = typer.Option(None, "--emit", help="text (default), json or tsv (ROBOT's report columns)."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_format: Optional[LintEmit] = typer.Option(None, "--format", "-f", hidden=True),
) -> None:
    """Report missing labels and comments, duplicate labels, root classes, missing ontology
    metadata, properties without domain or range, and individuals without a type."""
    from rsk.kb.ontology.lint import lint
    from rsk.kb.ontology.knowledge import load_graph

    emit = renamed(emit, old_format, "--emit", "--format/-f", default=LintEmit.text)
    result = lint(load_graph(ontology))
    if emit.value == "json":
        text = json.dumps(result.to_dict(), indent=2)
    elif emit.value == "tsv":
        rows = [["Level", "Rule Name", "Subject", "Message"]] + [p.as_row() for p in result.problems]
        text = "\n".join("\t".join(row) for row in rows)
    else:
        lines = [f"{p.severity.value.upper():5} {p.check}: {p.message}" for p in result.problems]
        c = result.counts
        lines.append(f"{result.entities} entities checked: {c['error']} errors, {c['warn']} warnings, "
                     f"{c['info']} infos")
        text = "\n".join(lines)
    write_output(text + "\n", out)
    raise typer.Exit(1 if result.fails(fail_on.value) else 0)


report.__doc__ = (report.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
