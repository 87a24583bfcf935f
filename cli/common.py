"""Helpers every sub-command shares: error handling, the one `--emit` vocabulary, output writing,
and the old option spellings that still work for one release.

    @command
    def reason(...): ...   # RskError -> `rsk: error: ...` on stderr and its exit code

Every output format is a value of `Emit`; a command offers the subset it writes, as an Enum made by
`emit_choices` (so its --help lists exactly those). Every output file is `-o/--out`.
"""
from __future__ import annotations

import functools
import sys
import traceback
from enum import Enum
from pathlib import Path
from typing import Callable, TypeVar

import typer

from rsk.errors import RskError

F = TypeVar("F", bound=Callable)

EXIT_CODES_HELP = (
    "Exit codes: 0 ok / consistent / conforms; 1 problems found (inconsistent, violations, "
    "unknown entity); 2 usage error; 3 input could not be loaded."
)


class State:
    """Process-wide CLI switches set by the top-level callback."""

    debug: bool = False


def command(fn: F) -> F:
    """Wrap a sub-command so an RskError becomes one line on stderr and its exit code."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except RskError as exc:
            if State.debug:
                traceback.print_exc(file=sys.stderr)
            typer.echo(f"rsk: error: {exc}", err=True)
            raise typer.Exit(exc.exit_code) from None

    return wrapper  # type: ignore[return-value]


class Emit(str, Enum):
    """Every output format of every command: rdflib's RDF format names, `text` for people, and
    the other formats commands write (results tables, pictures, pages, media)."""

    text = "text"
    ttl = "ttl"
    trig = "trig"
    nt = "nt"
    nquads = "nquads"
    json_ld = "json-ld"
    json = "json"
    jsonl = "jsonl"
    table = "table"
    csv = "csv"
    tsv = "tsv"
    md = "md"
    dot = "dot"
    svg = "svg"
    png = "png"
    html = "html"
    mp4 = "mp4"


def emit_choices(name: str, *values: str) -> type[Enum]:
    """A command's `--emit` choices: an Enum of some `Emit` values (in the order given), so typer
    validates and lists exactly what the command writes."""
    unknown = [v for v in values if v not in Emit._value2member_map_]
    if unknown:
        raise ValueError(f"not Emit values: {unknown}")
    members = {Emit(v).name: v for v in values}
    return Enum(name, members, type=str)  # type: ignore[return-value]


def deprecated(old: str, new: str) -> None:
    """One line on stderr for an option spelling kept for one release."""
    typer.echo(f"rsk: warning: {old} is deprecated and will be removed in the next release; use {new}", err=True)


def renamed(new, old, new_flag: str, old_flag: str, default=None):
    """The value of an option renamed from `old_flag` to `new_flag`: the old spelling works, with a
    warning, for one release; both at once is a usage error."""
    from rsk.errors import UsageError

    if old is not None:
        if new is not None:
            raise UsageError(f"{old_flag} is the old spelling of {new_flag}: give {new_flag} only")
        deprecated(old_flag, new_flag)
        return old
    return default if new is None else new


def write_output(data: str | bytes, out: Path | None) -> None:
    """Write to a file atomically (a failed run never leaves half a file), or to stdout."""
    if out is None:
        if isinstance(data, bytes):
            sys.stdout.buffer.write(data)
            sys.stdout.flush()
        else:
            typer.echo(data, nl=not data.endswith("\n"))
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_bytes(data if isinstance(data, bytes) else data.encode())
    tmp.replace(out)
