"""Limits every SPARQL query meets before it reaches an engine: size, nesting depth, chain length.

    check_query(text)                     # raises QueryError (exit 2) naming the limit passed

Oxigraph parses and evaluates a query recursively, so a small query can overflow its stack: a 20 KB
query nested 5,000 groups deep kills `rsk sparql` with a segfault and the server behind `rsk
serve` without a word. Measured on oxigraph 0.5.13 (a server thread has a 2 MB stack), the server
died at 1,000 nested groups, 250 nested `FILTER EXISTS` or function calls, 1,000 BINDs, 2,000
UNIONs or `+` terms, 4,000 triple patterns or `||` terms; it survived every one of these at 62
levels of nesting around a chain of 1,000. So a query is refused, before any engine sees it, when

- its text is over `MAX_QUERY_BYTES` (1 MiB);
- brackets `{ ( [` nest more than `MAX_DEPTH` (64) deep: hand-written queries nest under 10;
- it holds more than `MAX_ELEMENTS` (1,000) of the things that nest in the engine's tree: brackets,
  the separators `. ; ,`, operators, and the keywords that open a pattern (UNION, OPTIONAL, BIND,
  FILTER, ...). The rows of a VALUES block are data, not nesting, and do not count.

Strings, IRIs and comments are blanked out first, so their contents never count. The same check
guards `rsk sparql` and the `rsk serve` proxy; both also refuse SERVICE unless it is allowed.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from rsk.errors import QueryError, UsageError
from rsk.kb.graph.timeindex import strip_opaque

MAX_QUERY_BYTES = 1 << 20
MAX_DEPTH = 64
MAX_ELEMENTS = 1000
MAX_TIMEOUT = 7 * 24 * 3600.0  # a week: past that a time-out is a typo (and overflows thread waits)

_SERVICE = re.compile(r"(?<![?$:\w])SERVICE\b", re.I)  # not ?service, not ex:service
# Operators and keywords that add a level to the engine's tree; `a-b` in a prefixed name counts as
# one more, which only makes the bound a little stricter.
_ELEMENT = re.compile(
    r"\|\||&&|!=|<=|>=|[.;,|/^!=<>+*-]"
    r"|(?<![?$:\w])(?:UNION|OPTIONAL|MINUS|FILTER|BIND|GRAPH|SERVICE|EXISTS|VALUES)(?![\w:])",
    re.I,
)
_VALUES = re.compile(r"(?<![?$:\w])VALUES(?![\w:])", re.I)


@dataclass(frozen=True)
class QueryShape:
    """What the check measured: bytes, deepest nesting, elements (VALUES rows left out)."""

    size: int
    depth: int
    elements: int


def measure(query: str) -> QueryShape:
    """Size, bracket depth and element count of a query (see the module docstring)."""
    code = strip_opaque(query)
    depth = deepest = 0
    for ch in code:
        if ch in "{([":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "})]":
            depth = max(depth - 1, 0)
    return QueryShape(len(query.encode("utf-8", "surrogatepass")), deepest,
                      _count_elements(_drop_values_data(code)))


def _drop_values_data(code: str) -> str:
    """The code with the body of every VALUES block blanked (its rows are flat data)."""
    out, pos = [], 0
    for m in _VALUES.finditer(code):
        if m.start() < pos:
            continue
        brace = code.find("{", m.end())
        if brace < 0:
            break
        depth, end = 0, brace
        for end in range(brace, len(code)):
            if code[end] == "{":
                depth += 1
            elif code[end] == "}":
                depth -= 1
                if depth == 0:
                    break
        out.append(code[pos:brace + 1])
        out.append(" " * (end - brace - 1))
        pos = end
    out.append(code[pos:])
    return "".join(out)


def _count_elements(code: str) -> int:
    return sum(code.count(ch) for ch in "{([") + len(_ELEMENT.findall(code))


def calls_service(query: str) -> bool:
    """Whether the query calls SERVICE (looked at outside strings, IRIs and comments)."""
    return bool(_SERVICE.search(strip_opaque(query)))


def check_query(query: str, *, allow_service: bool = False, flag: str = "--allow-service") -> QueryShape:
    """Raise QueryError when the query is over a limit, or calls SERVICE unless allowed."""
    if "\x00" in query:
        raise QueryError("the query holds a NUL character: is it a binary file? give SPARQL text")
    size = len(query.encode("utf-8", "surrogatepass"))
    if size > MAX_QUERY_BYTES:
        raise QueryError(f"the query is {size:,} bytes, over the limit of {MAX_QUERY_BYTES:,}; "
                         "move long VALUES lists into the store, or split the query")
    shape = measure(query)
    if shape.depth > MAX_DEPTH:
        raise QueryError(f"the query nests {{ ( [ {shape.depth} deep, over the limit of {MAX_DEPTH} "
                         "(deeper queries can crash the engine); flatten it")
    if shape.elements > MAX_ELEMENTS:
        raise QueryError(f"the query has {shape.elements:,} patterns and operators, over the limit of "
                         f"{MAX_ELEMENTS:,} (longer chains can crash the engine); split it, or put long "
                         "lists of values in a VALUES block")
    if not allow_service and calls_service(query):
        raise QueryError(f"the query calls SERVICE (a remote endpoint); rsk refuses that unless {flag}")
    return shape


def check_timeout(timeout: float | None, flag: str = "--timeout") -> None:
    """A time-out is a positive, finite number of seconds up to a week (nan, inf, 1e308 are not)."""
    if timeout is None:
        return
    if not math.isfinite(timeout) or not 0 < timeout <= MAX_TIMEOUT:
        raise UsageError(f"{flag} {timeout:g}: must be a number of seconds above 0 and at most "
                         f"{MAX_TIMEOUT:.0f} (a week)")
