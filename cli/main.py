"""The `rsk` application: assembles the sub-commands, nothing else.

    rsk --help
"""
from __future__ import annotations

import importlib

import typer

from rsk import __version__
from rsk.cli.common import EXIT_CODES_HELP, State

app = typer.Typer(
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    add_completion=False,
    help="rsk, the Robot Semantics Kit: reason over the manipulation ontology, caption videos "
    "into a time-stamped RDF dynamic knowledge graph, query it with SPARQL and check it with "
    "SHACL.\n\n" + EXIT_CODES_HELP,
)

# (module in rsk.cli, function, command name); each module keeps heavy imports inside its functions
# so that `rsk --help` stays instant.
COMMANDS = [
    ("reason", "reason", "reason"),
    ("report", "report", "report"),
    ("stats", "stats", "stats"),
    ("parse", "parse", "parse"),
    ("query", "query", "query"),
    ("sparql", "sparql", "sparql"),
    ("merge", "merge", "merge"),
    ("info", "info", "info"),
    ("validate", "validate", "validate"),
    ("episodes", "episodes", "episodes"),
    ("ask", "ask", "ask"),
    ("synth", "synth", "synth"),
    ("caption", "caption", "caption"),
    ("train", "train", "train"),
    ("evaluate", "evaluate", "evaluate"),
    ("draw", "draw", "draw"),
    ("view", "view", "view"),
    ("serve", "serve", "serve"),
]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"rsk {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    debug: bool = typer.Option(False, "--debug", help="Show the traceback of rsk errors too."),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    State.debug = debug


for _module, _function, _name in COMMANDS:
    try:
        _mod = importlib.import_module(f"rsk.cli.{_module}")
    except ModuleNotFoundError as _exc:
        if _exc.name != f"rsk.cli.{_module}":
            raise
        continue
    _fn = getattr(_mod, _function)
    # Every --help states the exit codes; commands that explain their own keep theirs.
    _epilog = None if "Exit codes" in (_fn.__doc__ or "") else EXIT_CODES_HELP
    app.command(_name, epilog=_epilog)(_fn)
