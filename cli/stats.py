"""`rsk stats`: counts of an ontology and the OWL 2 profile it falls in.

    rsk stats --ontology ../shared/reference/authors_object_onto.owl --emit json
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

StatsEmit = emit_choices("StatsEmit", "text", "json")


@command
def stats(
    ontology: Optional[Path] = typer.Option(
        None, "--ontology", help="OWL file to count; default: the bundled robot_semantics ontology."),
    emit: Optional[StatsEmit] = typer.Option(None, "--emit", help="text (default) or json."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_format: Optional[StatsEmit] = typer.Option(None, "--format", "-f", hidden=True),
) -> None:
    """Classes, properties, individuals, restrictions by kind, axioms, and the OWL 2 profile."""
    from rsk.kb.ontology.knowledge import load_graph
    from rsk.kb.ontology.stats import ontology_stats

    emit = renamed(emit, old_format, "--emit", "--format/-f", default=StatsEmit.text)
    s = ontology_stats(load_graph(ontology))
    if emit.value == "json":
        write_output(json.dumps(s.to_dict(), indent=2) + "\n", out)
        return
    kinds = ", ".join(f"{k} {v}" for k, v in s.restrictions.items()) or "none"
    axioms = ", ".join(f"{k} {v}" for k, v in s.axioms.items()) or "none"
    lines = [
        f"ontology: {s.iri or '(no owl:Ontology)'}",
        f"classes: {s.classes}",
        f"object properties: {s.object_properties}",
        f"data properties: {s.data_properties}",
        f"annotation properties: {s.annotation_properties}",
        f"individuals: {s.individuals}",
        f"restrictions: {sum(s.restrictions.values())} ({kinds})",
        f"logical axioms: {s.logical_axioms} ({axioms})",
        f"annotation assertions: {s.annotation_assertions}",
        f"triples: {s.triples}",
        f"OWL 2 profile: {s.profile}" + (f" (within {', '.join(s.within)})" if len(s.within) > 1 else ""),
    ]
    lines += [f"  not {p}: {'; '.join(why)}" for p, why in s.profiles.items() if why and p != s.profile]
    write_output("\n".join(lines) + "\n", out)


stats.__doc__ = (stats.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
