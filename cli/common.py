"""Helpers every sub-command shares: error handling, the `--emit` enum, output writing.

    @command
    def reason(...): ...   # RskError -> `rsk: error: ...` on stderr and its exit code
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
    """RDF output formats: values are rdflib format names, plus `text` for people."""

    text = "text"
    ttl = "ttl"
    trig = "trig"
    nt = "nt"
    nquads = "nquads"
    json_ld = "json-ld"


class Runtime(str, Enum):
    """What runs the networks: onnxruntime (no torch needed) or PyTorch (the reference)."""

    onnx = "onnx"
    torch = "torch"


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
