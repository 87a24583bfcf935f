"""`rsk sparql SOURCE QUERY`: SPARQL over a saved graph, a store or an endpoint, narrowed in time.

    rsk sparql run.trig 'SELECT ?t WHERE { GRAPH ?g { ?e a ?t } }' --between 3 5
"""
from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, check_writable, command, write_output


class ResultFormat(str, Enum):
    table = "table"
    csv = "csv"
    tsv = "tsv"
    json = "json"


@command
def sparql(
    source: str = typer.Argument(..., help="Saved graph (ttl trig nq nt jsonld), store directory or http(s) endpoint."),
    query: Optional[str] = typer.Argument(None, help="The SPARQL query (or use --file)."),
    file: Optional[Path] = typer.Option(None, "--file", "-f", help="Read the query from this .rq file."),
    at: Optional[float] = typer.Option(None, "--at", help="Bind ?g to the clip graphs whose interval contains T seconds."),
    between: Optional[tuple[float, float]] = typer.Option(None, "--between", help="Bind ?g to the clip graphs meeting [A, B] seconds."),
    fmt: ResultFormat = typer.Option(ResultFormat.table, "--format", help="table, csv, tsv or json (SPARQL 1.1 results)."),
    timeout: Optional[float] = typer.Option(None, "--timeout", help="Stop the query after S seconds."),
    allow_update: bool = typer.Option(False, "--allow-update", help="Allow SPARQL updates (INSERT, DELETE, ...)."),
    allow_service: bool = typer.Option(False, "--allow-service", help="Allow SERVICE calls to other endpoints."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Write to FILE instead of stdout."),
) -> None:
    """Run a SPARQL query, read-only unless --allow-update.

    --at/--between find the clips in range through the time index and inject them as
    VALUES ?g { ... } at the head of the WHERE clause: name the clip graphs GRAPH ?g { ... }.
    """
    from rsk.errors import UsageError
    from rsk.kb.graph.sources import load_source
    from rsk.kb.graph.sources import sparql as run_sparql
    from rsk.kb.graph.store import open_store

    check_writable(output)
    if (query is None) == (file is None):
        raise UsageError("give the query as an argument or with --file, not both or neither")
    text = query if query is not None else _read(file)
    store = open_store(source) if allow_update and not Path(source).is_file() else load_source(source)
    try:
        result = run_sparql(store, text, at=at, between=between, timeout=timeout,
                            allow_update=allow_update, allow_service=allow_service)
    finally:
        store.close()
    write_output(result.render(fmt.value) if result is not None else "update done\n", output)


def _read(path: Path) -> str:
    from rsk.errors import UsageError

    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise UsageError(f"{path}: not a SPARQL text file (not UTF-8 at byte {exc.start}); give a .rq file") from None
    except OSError as exc:
        raise UsageError(f"{path}: cannot read the query file ({exc.strerror})") from None


sparql.__doc__ = (sparql.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
