"""`rsk ask SOURCE "question"`: a question in controlled English over the steps, compiled to SPARQL.

    rsk ask examples/demo_graph.trig "what did the wam pour into the glass_cup?"
    rsk ask run.trig "when did the human grasp the glass cup?" --show-sparql --emit csv
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, check_writable, command, emit_choices, write_output


AskEmit = emit_choices("AskEmit", "table", "json", "csv")


@command
def ask(
    source: str = typer.Argument(..., help="A saved graph, a store folder or an endpoint URL."),
    question: str = typer.Argument(..., help="The question, e.g. \"what did the human pour into the centric_bowl?\""),
    emit: AskEmit = typer.Option(AskEmit.table, "--emit", help="table, json or csv."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write the answer to FILE instead of stdout."),
    show_sparql: bool = typer.Option(
        False, "--show-sparql",
        help="Print the SPARQL the question compiles to (on stderr) and answer by it, not from the step table."),
    agents: Optional[str] = typer.Option(
        None, "--agents", help="The agents that work where the camera is (e.g. human,wam), for what comes next "
                               "when the steps are derived here (as `rsk episodes --agents`)."),
    transitions: Optional[Path] = typer.Option(
        None, "--transitions", help="A transition table of your own tasks (tools/learn_transitions.py -o FILE), "
                                    "used where the steps are derived here (as `rsk episodes --transitions`)."),
) -> None:
    """Answer a question about what happened, when, to what, and what comes next.

    Forms: who/what/which ... ; when did A <verb> X ; what did A pour into|from C ; which container did A
    pour S from|into ; how long / how many times did A <verb> X ; what is A holding at T s ; what happened
    before|after A <verb> X ; what is in C [now | at T s] ; what will A do next. Verbs: grasp, hold, move,
    pour, release, point (any tense). Nouns: ontology labels (`glass cup`, `glass_cup`, `cup`).
    When SOURCE holds no steps they are derived in memory first (as `rsk episodes` does).
    Exit 0 with answers, 1 when nothing answers the question.
    """
    from rsk.kb.episodes.decoder import parse_workcell
    from rsk.kb.episodes.episode import has_steps, with_episodes
    from rsk.kb.episodes.question import ask as ask_question
    from rsk.kb.episodes.grammar import TaskGrammar
    from rsk.kb.episodes.question import compile_question
    from rsk.kb.graph.store import open_store

    compile_question(question)  # an unreadable question fails before the source is read
    workcell = parse_workcell(agents)
    grammar = TaskGrammar.from_file(transitions) if transitions is not None else None
    check_writable(out)
    store = open_store(source, read_only=True)
    if not has_steps(store):
        store = with_episodes(store, grammar, causal=False, workcell=workcell).store
    elif workcell is not None or grammar is not None:
        given = " and ".join(o for o, v in (("--agents", workcell), ("--transitions", grammar)) if v is not None)
        typer.echo(f"rsk: note: {source} holds its steps already, with their expectations; {given} applies where "
                   f"rsk derives them (`rsk episodes SOURCE --write` with {given} derives them again)", err=True)
    try:
        # --show-sparql answers by the SPARQL it prints (the reference path); otherwise a store folder is
        # answered from its step table, the same rows
        answer = ask_question(store, question, fast=False if show_sparql else None)
    finally:
        store.close()
    if show_sparql:
        typer.echo(answer.question.sparql, err=True)
    text = {"table": answer.table, "json": lambda: answer.json() + "\n", "csv": answer.csv}[emit.value]()
    write_output(text, out)
    if not answer.rows:
        raise typer.Exit(1)


ask.__doc__ = (ask.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
