"""The one-line contract for what typer/click reject before a command runs, and for warnings.

    app = typer.Typer(cls=RskGroup); app.command(cls=RskCommand)(fn)

Every option error is one line on stderr and exit 2, in the words rsk uses for its own errors:

    rsk: error: --port -1: must be 0-65535

instead of click's usage line and typer's boxed panel. Float options refuse nan and inf (and values
past 1e12) before the command sees them. While a command runs, warnings of third-party libraries
(torch, OpenCV, rdflib, ...) are silenced, OpenCV's native log included; `rsk --debug` shows them.
A `RskNote` warning from rsk's own library is printed as `rsk: note: ...`.
"""
from __future__ import annotations

import contextlib
import math
import os
import re
import sys
import warnings
from typing import Any, Iterator, Sequence

import typer
from typer.core import TyperCommand, TyperGroup

try:  # typer >= 0.2x vendors click
    from typer import _click as click
except ImportError:  # pragma: no cover - older typer on plain click
    import click  # type: ignore[no-redef]

from rsk.errors import RskNote

MAX_FLOAT = 1e12
_ABORT = tuple({getattr(click.exceptions, "Abort", typer.Abort), typer.Abort})


def _option_value(argv: Sequence[str], opts: Sequence[str]) -> str | None:
    """The text the user gave for an option (`--port -1` or `--port=-1`), for the message."""
    for i, arg in enumerate(argv):
        for opt in opts:
            if arg == opt and i + 1 < len(argv):
                return argv[i + 1]
            if arg.startswith(opt + "="):
                return arg[len(opt) + 1:]
    return None


def _why(exc: Exception, param: Any) -> str:
    """The reason a value was refused, as `must be ...`."""
    low = getattr(param, "min", None)
    high = getattr(param, "max", None)
    if low is None and high is None:  # click's own range types
        low, high = getattr(getattr(param, "type", None), "min", None), getattr(getattr(param, "type", None), "max", None)
    cause = exc.__cause__
    kind = ""
    if cause is not None and hasattr(cause, "errors"):
        with contextlib.suppress(Exception):
            kind = cause.errors()[0].get("type", "")
    message = exc.message if hasattr(exc, "message") else str(exc)
    if kind in ("greater_than_equal", "less_than_equal", "greater_than", "less_than") or "not in the range" in message:
        if low is not None and high is not None:
            return f"must be {low}-{high}"
        if low is not None:
            return f"must be at least {low}" if kind != "greater_than" else f"must be above {low}"
        if high is not None:
            return f"must be at most {high}" if kind != "less_than" else f"must be below {high}"
    if kind == "int_parsing" or "valid integer" in message:
        return "must be a whole number"
    if kind == "float_parsing" or "valid number" in message or "is not a valid float" in message:
        return "must be a number"
    choices = re.search(r"is not one of (.*?)\.?$", message)
    if choices:
        return "must be one of " + choices.group(1).replace("'", "")
    message = re.sub(r"^Value error, ", "", message).rstrip(".")
    return message[:1].lower() + message[1:]


def one_line(exc: Exception, argv: Sequence[str], commands: Sequence[str] = ()) -> str:
    """click's usage error as rsk's one line (without the `rsk: error: ` prefix)."""
    ctx = getattr(exc, "ctx", None)
    where = ctx.command_path if ctx is not None else "rsk"
    if where == "rsk":  # errors raised while parsing a sub-command's options carry no context
        first = next((a for a in argv if not a.startswith("-")), None)
        if first in commands:
            where = f"rsk {first}"
    hint = f"see `{where} --help`"
    name = type(exc).__name__
    param = getattr(exc, "param", None)
    if name == "BadParameter" and param is not None:
        opts = list(getattr(param, "opts", []) or [param.name])
        flag = opts[0] if opts[0].startswith("-") else opts[0].upper()
        value = None
        cause = exc.__cause__
        if cause is not None and hasattr(cause, "errors"):
            with contextlib.suppress(Exception):
                value = cause.errors()[0].get("input")
        if value is None:
            value = _option_value(argv, opts)
        shown = f"{flag} {value}" if value is not None else flag
        return f"{shown}: {_why(exc, param)}"
    if name == "MissingParameter" and param is not None:
        what = "argument" if getattr(param, "param_type_name", "") == "argument" or not param.opts[0].startswith("-") else "option"
        label = param.name.upper() if what == "argument" else param.opts[0]
        return f"`{where}` needs {label}; {hint}"
    if name == "NoSuchOption":
        option = getattr(exc, "option_name", "") or ""
        near = sorted(getattr(exc, "possibilities", None) or [])
        maybe = f" (did you mean {', '.join(near)}?)" if near else ""
        return f"`{where}` has no option {option}{maybe}; {hint}"
    message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
    message = " ".join(message.split()).rstrip(".")
    return f"{message[:1].lower() + message[1:]}; {hint}"


class RskGroup(TyperGroup):
    """The `rsk` group: click's usage errors become `rsk: error: ...` and exit 2."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True, windows_expand_args: bool = True,
             **extra: Any) -> Any:
        argv = list(sys.argv[1:] if args is None else args)
        if not standalone_mode:
            return super().main(argv, prog_name, complete_var, False, windows_expand_args, **extra)
        try:
            code = super().main(argv, prog_name or "rsk", complete_var, False, windows_expand_args, **extra)
        except click.exceptions.ClickException as exc:
            if type(exc).__name__ == "NoArgsIsHelpError":  # `rsk` alone: the help (typer's rich
                if exc.format_message().strip():             # help is already printed)
                    typer.echo(exc.format_message())
                sys.exit(exc.exit_code)
            typer.echo(f"rsk: error: {one_line(exc, argv, list(self.commands))}", err=True)
            sys.exit(exc.exit_code)
        except _ABORT:
            typer.echo("rsk: interrupted", err=True)
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)


class RskCommand(TyperCommand):
    """A sub-command whose float options must be finite numbers of sensible size."""

    def invoke(self, ctx: Any) -> Any:
        by_name = {p.name: p for p in self.params}
        for name, value in ctx.params.items():
            for v in value if isinstance(value, (tuple, list)) else (value,):
                if isinstance(v, float) and (not math.isfinite(v) or abs(v) > MAX_FLOAT):
                    why = "must be a finite number" if not math.isfinite(v) else f"must be at most {MAX_FLOAT:g}"
                    raise click.exceptions.BadParameter(why, ctx=ctx, param=by_name.get(name))
        return super().invoke(ctx)


@contextlib.contextmanager
def quiet_third_party(debug: bool = False) -> Iterator[None]:
    """Silence warnings of other libraries (shown with --debug); print rsk's notes as one line."""
    if not debug:
        os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # read when cv2 is first imported
        cv2 = sys.modules.get("cv2")
        if cv2 is not None:
            with contextlib.suppress(Exception):
                cv2.setLogLevel(0)
    with warnings.catch_warnings():
        if not debug:
            warnings.simplefilter("ignore")
        warnings.simplefilter("always", RskNote)
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, RskNote):
                typer.echo(f"rsk: note: {message}", err=True)
            elif debug:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        try:
            yield
        finally:
            warnings.showwarning = shown
