"""The `rsk` application: assembles the sub-commands, nothing else.

    rsk --help
"""
from __future__ import annotations

import importlib

import typer

from rsk import __version__
from rsk.cli.common import EXIT_CODES_HELP, State
from rsk.errors import EXIT_LOAD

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


def _unavailable(name: str, error: BaseException):
    """A stand-in for a command whose module failed to import: listed in `rsk --help`, and run it
    says why (exit 3), instead of the command silently missing."""
    reason = f"{type(error).__name__}: {error}".splitlines()[0]

    def unavailable(args: list[str] = typer.Argument(None, hidden=True)) -> None:
        typer.echo(f"rsk: error: `rsk {name}` cannot load ({reason}); reinstall rsk (make install)", err=True)
        raise typer.Exit(EXIT_LOAD)

    unavailable.__doc__ = f"(cannot load: {reason})"
    return unavailable


def assemble(target: typer.Typer, commands: list[tuple[str, str, str]]) -> None:
    """Register each (module in rsk.cli, function, command name) on `target`."""
    for module, function, name in commands:
        try:
            fn = getattr(importlib.import_module(f"rsk.cli.{module}"), function)
        except Exception as exc:  # a broken or missing module: the command says so when run
            target.command(name, context_settings={"allow_extra_args": True, "ignore_unknown_options": True})(
                _unavailable(name, exc))
            continue
        # Every --help states the exit codes; commands that explain their own keep theirs.
        epilog = None if "Exit codes" in (fn.__doc__ or "") else EXIT_CODES_HELP
        target.command(name, epilog=epilog)(fn)


assemble(app, COMMANDS)
