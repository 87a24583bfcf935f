"""`rsk episodes SOURCE`: the clips smoothed into steps, grouped into tasks, with what comes next.

    rsk episodes examples/demo_graph.trig
    rsk episodes run.trig --emit trig -o run-episodes.trig      # clips and steps in one file
    rsk episodes run.trig --transitions my-tasks.json           # the step statistics of your own tasks
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, check_writable, command, emit_choices, write_output

# text for people, json, or an RDF format (the source's clips plus the steps, tasks, expectations)
EpisodesEmit = emit_choices("EpisodesEmit", "text", "json", "ttl", "trig", "nquads", "nt", "json-ld")


@command
def episodes(
    source: str = typer.Argument(..., help="A saved graph (.trig, .nq, .ttl), a store folder or an endpoint URL."),
    emit: EpisodesEmit = typer.Option(EpisodesEmit.text, "--emit", help="text, json, or ttl/trig/nquads/nt/json-ld: "
                                      "the source's clips with the steps, tasks and expectations beside them."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write to FILE (atomically) instead of stdout."),
    write: bool = typer.Option(False, "--write", help="Also write the steps into SOURCE (a store folder or endpoint), "
                               "replacing an earlier smoothing; the clips stay."),
    raw: bool = typer.Option(False, "--raw", help="No smoothing: a step is a run of clips with the same caption."),
    agents: Optional[str] = typer.Option(None, "--agents", help="The agents that work where the camera is, comma-separated "
                                         "(e.g. human,wam): the expected next steps follow what training showed "
                                         "with those agents present (a human who shares the cell with a robot "
                                         "hands over after pointing)."),
    transitions: Optional[Path] = typer.Option(None, "--transitions", help="A transition table (JSON, from "
                                               "tools/learn_transitions.py -o FILE) learned from annotated runs of "
                                               "your own tasks, instead of the bundled one (the synthetic training "
                                               "script: grasp, hold, move, pour, move, release)."),
) -> None:
    """Smooth the clips of SOURCE into steps under the ontology's task grammar, group them into tasks.

    Steps are decoded by Viterbi over step states: what each clip said with its word probabilities,
    which step may follow which (the ontology's rs:directlyFollowedBy axioms), the held object kept from
    grasp to release, and transition statistics learned from training annotations. Each step has an
    OWL-Time interval and prov:wasDerivedFrom its clips; each clip and step an rs:expectedNext.
    """
    from rsk.kb.episodes.decoder import parse_workcell
    from rsk.kb.episodes.episode import episodes_json, narrative, with_episodes
    from rsk.kb.episodes.grammar import TaskGrammar
    from rsk.kb.graph.sources import serialize

    workcell = parse_workcell(agents)
    grammar = TaskGrammar.from_file(transitions) if transitions is not None else None  # before the source is read
    check_writable(out)
    result = with_episodes(source, grammar, smooth=not raw, write=write, workcell=workcell)
    try:
        if emit is EpisodesEmit.text:
            write_output(narrative(result.episodes), out)
        elif emit is EpisodesEmit.json:
            write_output(json.dumps(episodes_json(result.episodes), indent=1) + "\n", out)
        else:
            write_output(serialize(result.store, emit.value), out)
    finally:
        result.store.close()


episodes.__doc__ = (episodes.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
