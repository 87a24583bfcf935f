"""`rsk stats`: counts of an ontology and the OWL 2 profile it falls in.

    rsk stats --ontology ../shared/reference/authors_object_onto.owl --format json
"""
from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command


class StatsFormat(str, Enum):
    text = "text"
    json = "json"


@command
def stats(
    ontology: Optional[Path] = typer.Option(
        None, "--ontology", help="OWL file to count; default: the bundled robot_semantics ontology."),
    format: StatsFormat = typer.Option(StatsFormat.text, "--format", "-f", help="Output format."),
) -> None:
    """Classes, properties, individuals, restrictions by kind, axioms, and the OWL 2 profile."""
    from rsk.kb.ontology.knowledge import load_graph
    from rsk.kb.ontology.stats import ontology_stats

    s = ontology_stats(load_graph(ontology))
    if format is StatsFormat.json:
        typer.echo(json.dumps(s.to_dict(), indent=2))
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
    typer.echo("\n".join(lines))


stats.__doc__ = (stats.__doc__ or "") + "\n\n" + EXIT_CODES_HELP
