"""`rsk sparql SOURCE QUERY`: SPARQL over a saved graph, a store or an endpoint, narrowed in time.

    rsk sparql run.trig 'SELECT ?t WHERE { GRAPH ?g { ?e a ?t } }' --between 3 5

Also where a query answer (`rsk.kb.graph.store.QueryResult`, rdflib terms) becomes text: a table for
people, CSV, TSV, or the SPARQL 1.1 JSON results format.
"""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, command, emit_choices, renamed, write_output

SparqlEmit = emit_choices("SparqlEmit", "table", "csv", "tsv", "json")


@command
def sparql(
    source: str = typer.Argument(..., help="Saved graph (ttl trig nq nt jsonld), store directory or http(s) endpoint."),
    query: Optional[str] = typer.Argument(None, help="The SPARQL query (or use --file)."),
    file: Optional[Path] = typer.Option(None, "--file", "-f", help="Read the query from this .rq file."),
    at: Optional[float] = typer.Option(None, "--at", help="Bind ?g to the clip graphs whose interval contains T seconds."),
    between: Optional[tuple[float, float]] = typer.Option(None, "--between", help="Bind ?g to the clip graphs meeting [A, B] seconds."),
    emit: Optional[SparqlEmit] = typer.Option(None, "--emit", help="table (default), csv, tsv or json (SPARQL 1.1 results)."),
    timeout: Optional[float] = typer.Option(None, "--timeout", help="Stop the query after S seconds."),
    allow_update: bool = typer.Option(False, "--allow-update", help="Allow SPARQL updates (INSERT, DELETE, ...)."),
    allow_service: bool = typer.Option(False, "--allow-service", help="Allow SERVICE calls to other endpoints."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write to FILE instead of stdout."),
    old_format: Optional[SparqlEmit] = typer.Option(None, "--format", hidden=True),
    old_output: Optional[Path] = typer.Option(None, "--output", hidden=True),
) -> None:
    """Run a SPARQL query, read-only unless --allow-update.

    --at/--between find the clips in range through the time index and inject them as
    VALUES ?g { ... } at the head of the WHERE clause: name the clip graphs GRAPH ?g { ... }.
    """
    from rsk.errors import UsageError
    from rsk.kb.graph.sources import sparql as run_sparql
    from rsk.kb.graph.store import open_store

    emit = renamed(emit, old_format, "--emit", "--format", default=SparqlEmit.table)
    out = renamed(out, old_output, "--out", "--output")
    if (query is None) == (file is None):
        raise UsageError("give the query as an argument or with --file, not both or neither")
    text = query if query is not None else _read(file)
    store = open_store(source, read_only=not allow_update)
    try:
        result = run_sparql(store, text, at=at, between=between, timeout=timeout,
                            allow_update=allow_update, allow_service=allow_service)
    finally:
        store.close()
    write_output(render(result, emit.value) if result is not None else "update done\n", out)


def _read(path: Path) -> str:
    from rsk.errors import UsageError

    try:
        return path.read_text()
    except OSError as exc:
        raise UsageError(f"{path}: cannot read the query file ({exc.strerror})") from None


# --- rendering a QueryResult -----------------------------------------------------------------------


def render(result: Any, fmt: str = "table") -> str:
    """A QueryResult as text: `table`, `csv`, `tsv` or `json` (ASK: true/false; CONSTRUCT: N-Triples)."""
    from rsk.kb.rdf import nt_term

    if result.kind == "ask":
        if fmt == "json":
            return json.dumps({"head": {}, "boolean": result.boolean}) + "\n"
        return ("true" if result.boolean else "false") + "\n"
    if result.kind == "graph":
        return "".join(f"{nt_term(s)} {nt_term(p)} {nt_term(o)} .\n" for s, p, o in result.triples)
    if fmt == "json":
        bindings = [{v: _json_term(t) for v, t in zip(result.variables, row) if t is not None} for row in result.rows]
        return json.dumps({"head": {"vars": result.variables}, "results": {"bindings": bindings}}) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\r\n")
        w.writerow(result.variables)
        for r in result.rows:
            w.writerow(["" if t is None else str(t) for t in r])
        return buf.getvalue()
    if fmt == "tsv":
        lines = ["\t".join("?" + v for v in result.variables)]
        lines += ["\t".join("" if t is None else nt_term(t) for t in r) for r in result.rows]
        return "\n".join(lines) + "\n"
    return _table(result)


def _json_term(t: Any) -> dict:
    from rdflib import BNode, Literal

    if isinstance(t, BNode):
        return {"type": "bnode", "value": str(t)}
    if not isinstance(t, Literal):
        return {"type": "uri", "value": str(t)}
    out = {"type": "literal", "value": str(t)}
    if t.language:
        out["xml:lang"] = t.language
    elif t.datatype is not None and str(t.datatype) != "http://www.w3.org/2001/XMLSchema#string":
        out["datatype"] = str(t.datatype)
    return out


_DECIMALS = {"http://www.w3.org/2001/XMLSchema#" + n for n in ("double", "float", "decimal")}


def _short(t: Any) -> str:
    from rdflib import BNode, Literal

    from rsk.kb.rdf import curie

    if t is None:
        return ""
    if isinstance(t, Literal):
        if str(t.datatype) in _DECIMALS:
            try:
                return f"{round(float(str(t)), 4):g}"
            except ValueError:
                return str(t)
        return str(t)
    if isinstance(t, BNode):
        return f"_:{t}"
    return curie(t) or f"<{t}>"


def _table(r: Any) -> str:
    cells = [[_short(t) for t in row] for row in r.rows]
    widths = [len(v) for v in r.variables]
    for row in cells:
        widths = [max(w, len(c)) for w, c in zip(widths, row)]
    line = lambda vals: "  ".join(v.ljust(w) for v, w in zip(vals, widths)).rstrip()  # noqa: E731
    out = [line(r.variables), line(["-" * w for w in widths])]
    out += [line(row) for row in cells]
    out.append(f"({len(r.rows)} row{'s' if len(r.rows) != 1 else ''})")
    return "\n".join(out) + "\n"


sparql.__doc__ = (sparql.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
