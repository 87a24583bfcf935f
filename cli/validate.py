"""`rsk validate`: check a saved dynamic graph (or an ontology) against rsk's SHACL shapes.

    rsk validate run.trig --emit text
"""
from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import List, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, check_writable, command, emit_choices, renamed, write_output

ReportEmit = emit_choices("ReportEmit", "text", "ttl", "json")


class Inference(str, Enum):
    none = "none"
    rdfs = "rdfs"
    owlrl = "owlrl"


class Layer(str, Enum):
    all = "all"
    clips = "clips"
    steps = "steps"


class Engine(str, Enum):
    auto = "auto"
    pyshacl = "pyshacl"
    turbo = "turbo"
    fast = "fast"  # the old name of auto, kept for one release


class State(str, Enum):
    auto = "auto"
    derive = "derive"
    stored = "stored"


@command
def validate(
    source: str = typer.Argument(..., help="A saved graph (.ttl .trig .nq .nt .jsonld .owl), a store folder or an endpoint URL."),
    shapes: Optional[List[Path]] = typer.Option(None, "--shapes", help="Shapes file or folder (repeatable); default: the bundled shapes."),
    emit: Optional[ReportEmit] = typer.Option(None, "--emit", help="Report format: text (default), ttl (a SHACL validation report) or json."),
    inference: Inference = typer.Option(Inference.none, "--inference", help="Entailment applied before validating."),
    engine: Engine = typer.Option(Engine.auto, "--engine", help="pyshacl is the reference; auto = turbo (pyshacl-turbo) when installed; fast is auto's old name."),
    state: State = typer.Option(State.auto, "--state", help="The clips' start states: auto derives them for runs that carry none (older graphs), derive recomputes every run's from its events, stored uses only what the graph carries."),
    ontology: Optional[Path] = typer.Option(None, "--ontology", help="Ontology to mix in (default: the bundled one)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write the report to this file instead of stdout."),
    layer: Layer = typer.Option(Layer.all, "--layer", help="all: the graph as it is; clips: the raw clips only; "
                                "steps: the smoothed steps (`rsk episodes`) checked as clips, derived first if absent."),
    old_format: Optional[ReportEmit] = typer.Option(None, "--format", hidden=True),
) -> None:
    """Validate SOURCE against SHACL shapes: clip metadata, events, commonsense rules over time.

    A source that is an ontology (an owl:Ontology, no clips) is checked with the ontology shapes.
    Exit 1 on any result of severity Violation; warnings are shown but do not fail.
    """
    from rsk.kb.rules import shacl

    emit = renamed(emit, old_format, "--emit", "--format", default=ReportEmit.text)
    check_writable(out)
    if layer is not Layer.all:
        from rsk.kb.episodes.episode import layer_of

        source = layer_of(source, layer.value)
    report = shacl.validate(source, shapes=list(shapes) if shapes else None, inference=inference.value,
                            engine=engine.value, ontology=shacl.load_ontology(ontology) if ontology else None,
                            state=state.value)
    if emit.value == "json":
        write_output(report.to_json() + "\n", out)
    elif emit.value == "ttl":
        write_output(report.graph().serialize(format="turtle"), out)
    else:
        write_output(report.text(), out)
    raise typer.Exit(0 if report.conforms else 1)


validate.__doc__ = (validate.__doc__ or "") + "\n" + EXIT_CODES_HELP
