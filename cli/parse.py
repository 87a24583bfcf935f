"""`rsk parse "SENTENCE"`: the triples of one command-language sentence, optionally with G_e (eq. 3).

    rsk parse "human pour cold_water from glass_cup to centric_bowl" --emit ttl
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

ParseEmit = emit_choices("ParseEmit", "text", "ttl", "nt", "json-ld", "json")


@command
def parse(
    sentence: str = typer.Argument(..., help="One sentence, e.g. \"wam hold plastic_bottle with water\"."),
    emit: ParseEmit = typer.Option(ParseEmit.text, "--emit", help="text, ttl, nt, json-ld (the triples) or json (the parse)."),
    with_knowledge: bool = typer.Option(False, "--with-knowledge", help="Add the ontology graph G_e of every entity (paper eq. 3)."),
    ontology: Optional[Path] = typer.Option(None, "--ontology", help="Ontology file to link words against; the bundled one if absent."),
    base: str = typer.Option("urn:rsk:parse/", "--base", help="Base IRI of the event and entity individuals."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_output: Optional[Path] = typer.Option(None, "--output", hidden=True),
) -> None:
    """Parse a caption into an event with roles and the paper's binary edges; link each word to the ontology.

    A word no ontology term matches is reported unknown (exit 1) after the output is written.
    """
    from rsk.errors import UnknownEntityError, UsageError
    from rsk.kb.ontology.command import Linker, command_json, command_text, parse as parse_sentence, sentence_graph
    from rsk.kb.ontology.knowledge import load_graph

    if with_knowledge and emit is ParseEmit.json:
        raise UsageError("--with-knowledge adds triples: use --emit ttl, nt, json-ld or text (json shows the parse)")
    graph = load_graph(ontology)
    cmd = parse_sentence(sentence, Linker.for_graph(graph))
    triples = sentence_graph(cmd, graph, with_knowledge=with_knowledge, base=base)
    if emit is ParseEmit.json:
        data = json.dumps(command_json(cmd), indent=2) + "\n"
    elif emit is ParseEmit.text:
        data = command_text(cmd, triples)
    else:
        data = triples.serialize(format="turtle" if emit is ParseEmit.ttl else emit.value)
    write_output(data, renamed(out, old_output, "--out", "--output"))
    if cmd.unknown:
        words = ", ".join(f"{l.token!r} (closest score {l.score:.2f})" for l in cmd.unknown)
        raise UnknownEntityError(f"unknown entity {words}: no ontology term matches; check the word or pass --ontology")


parse.__doc__ = (parse.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
