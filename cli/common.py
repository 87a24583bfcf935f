"""Helpers every sub-command shares: error handling, the `--emit` enum, output writing.

    @command
    def reason(...): ...   # RskError -> `rsk: error: ...` on stderr and its exit code
"""
from __future__ import annotations

import contextlib
import functools
import os
import sys
import traceback
from enum import Enum
from pathlib import Path
from typing import Callable, TypeVar

import typer

from rsk.errors import RskError, UsageError

F = TypeVar("F", bound=Callable)

EXIT_CODES_HELP = (
    "Exit codes: 0 ok / consistent / conforms; 1 problems found (inconsistent, violations, "
    "unknown entity); 2 usage error; 3 input could not be loaded."
)


class State:
    """Process-wide CLI switches set by the top-level callback."""

    debug: bool = False


def command(fn: F) -> F:
    """Wrap a sub-command: an RskError becomes one line on stderr and its exit code; SIGTERM is
    handled as Ctrl-C (exit 143 instead of 130); third-party warnings are silenced (--debug shows
    them) and rsk's own notes printed as `rsk: note: ...`."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from rsk.cli.contract import quiet_third_party
        from rsk.cli.signals import exit_code, sigterm_as_interrupt

        with sigterm_as_interrupt() as got, quiet_third_party(State.debug):
            try:
                return fn(*args, **kwargs)
            except RskError as exc:
                if State.debug:
                    traceback.print_exc(file=sys.stderr)
                typer.echo("rsk: error: " + " / ".join(line.strip() for line in str(exc).splitlines() if line.strip()),
                           err=True)  # one line, whatever a parser put in the message
                raise typer.Exit(exc.exit_code) from None
            except typer.Exit as exc:
                raise typer.Exit(exit_code(got, exc.exit_code)) from None
            except KeyboardInterrupt:
                typer.echo("rsk: interrupted" + (" (SIGTERM)" if got.signal else ""), err=True)
                raise typer.Exit(exit_code(got, 130)) from None

    return wrapper  # type: ignore[return-value]


class Emit(str, Enum):
    """RDF output formats: values are rdflib format names, plus `text` for people."""

    text = "text"
    ttl = "ttl"
    trig = "trig"
    nt = "nt"
    nquads = "nquads"
    json_ld = "json-ld"


def write_output(data: str | bytes, out: Path | None) -> None:
    """Write to a file atomically (a failed run never leaves half a file), or to stdout."""
    if out is None:
        if isinstance(data, bytes):
            sys.stdout.buffer.write(data)
            sys.stdout.flush()
        else:
            typer.echo(data, nl=not data.endswith("\n"))
        return
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data if isinstance(data, bytes) else data.encode())
        tmp.replace(out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise UsageError(f"{out}: cannot write the output ({exc.strerror or exc}); pick another path") from None


def check_writable(path: Path | None, flag: str = "-o") -> None:
    """Fail before any work when `path` cannot be written: a folder, a file under a file, a
    read-only place. Creates nothing (a probe file in the nearest existing folder is removed)."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a folder; give a file name")
    folder = path.parent
    while not folder.exists():
        if folder == folder.parent:
            break
        folder = folder.parent
    if not folder.is_dir():
        raise UsageError(f"{flag} {path}: {folder} is a file, not a folder; pick another path")
    probe = folder / f".rsk-probe-{os.getpid()}"
    try:
        probe.touch(exist_ok=False)
        probe.unlink()
        if path.exists() and not os.access(path, os.W_OK):
            raise PermissionError(13, "Permission denied")
    except FileExistsError:
        pass
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot write there ({exc.strerror or exc}); pick another path") from None
