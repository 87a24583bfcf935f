"""`rsk query ENTITY`: the ontology knowledge G_e of one entity, as text, RDF, JSON or a picture.

    rsk query centric_mug --depth 1 --emit svg -o centric_mug.svg
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

QueryEmit = emit_choices("QueryEmit", "text", "ttl", "json", "dot", "svg", "png")


@command
def query(
    entity: str = typer.Argument(..., help="A token (centric_mug), a label ('centric mug'), a CURIE (rs:CentricMug) or a class name."),
    ontology: Optional[Path] = typer.Option(None, "--ontology", help="Ontology file (RDF/XML, Turtle, ...); the bundled one if absent."),
    depth: Optional[int] = typer.Option(None, "--depth", min=1, help="Superclass levels to follow (1 = the paper's one-hop search); all if absent."),
    inferred: bool = typer.Option(False, "--inferred", help="Add the superclasses HermiT infers (needs Java), marked as inferred."),
    individuals: bool = typer.Option(False, "--individuals", help="Also show the entity's individuals."),
    emit: QueryEmit = typer.Option(QueryEmit.text, "--emit", help="text, ttl, json, dot, svg or png (svg/png need Graphviz)."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_output: Optional[Path] = typer.Option(None, "--output", hidden=True),
) -> None:
    """Show the commonsense graph G_e of an entity: superclasses, subclasses, definitions, restrictions, disjoint classes."""
    from rsk.kb.ontology import knowledge as onto

    link, graph, source = onto.query(entity, ontology, depth=depth, inferred=inferred, individuals=individuals)
    if link.method != "exact" and emit is not QueryEmit.text:
        typer.echo(f"rsk: note: {entity!r} -> {link.term} by close match (score {link.score:.2f})", err=True)
    if emit in (QueryEmit.ttl,):
        data = onto.entity_rdf(link.term, source, depth=depth, inferred=inferred, individuals=individuals).serialize(format="turtle")
    elif emit is QueryEmit.json:
        data = json.dumps(onto.entity_json(graph, link), indent=2) + "\n"
    elif emit is QueryEmit.text:
        data = onto.entity_text(graph, link)
    else:
        dot = onto.entity_dot(graph)
        data = dot if emit is QueryEmit.dot else onto.render_dot(dot, emit.value)
    write_output(data, renamed(out, old_output, "--out", "--output"))


query.__doc__ = (query.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
