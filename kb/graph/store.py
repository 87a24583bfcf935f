"""The one store protocol of rsk, its backend registry and `open_store`.

    store = open_store("build/run.oxigraph"); store.write(body); store.query("SELECT ...").rows

A `Store` holds quads (a default graph and named graphs) and answers SPARQL. Three backends, one
file each under `rsk.kb.graph.backends`, implement it: `memory` (Oxigraph in memory; a saved file
opens into one), `embedded` (an Oxigraph/RocksDB directory on disk) and `remote` (any SPARQL 1.1
Protocol endpoint). `open_store(spec)` picks one from the registry for a path, a URL or a saved
file; `register_backend` adds another (a new backend is one file and one registration).

A write is one TriG body (default-graph triples plus `GRAPH <g> { ... }` blocks, every term in
N-Triples form), stored whole or not at all. How durable a clip is once `append_clip` returns is
the store's `durability`, chosen when it is opened: `transaction` (each clip committed in its own
transaction or request) or `clip_log` (a store directory appends it to its crash-safe clip log,
loaded in the background; see `rsk.kb.graph.cliplog`). The store owns its time index
(`store.index`), kept up to date by `append_clip` and rebuilt after any other write.

Answers are rdflib terms (`QueryResult`); turning them into tables or JSON is the CLI's job.
"""
from __future__ import annotations

import re
import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from enum import Enum
from importlib import import_module
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from rsk.errors import QueryError, UsageError
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex
from rsk.kb.rdf import term_value

# Suffixes of saved graph files and the pyoxigraph format names they are read with.
FILE_FORMATS = {
    "ttl": "turtle", "turtle": "turtle", "trig": "trig", "nq": "nquads", "nquads": "nquads",
    "nt": "nt", "jsonld": "json-ld", "json-ld": "json-ld", "json": "json-ld",
    "rdf": "xml", "owl": "xml", "xml": "xml",
}
# The formats rsk writes; trig and nquads keep the clip graphs, the others flatten them.
EMIT_FORMATS = ("ttl", "trig", "nquads", "nt", "json-ld")
KEEPS_GRAPHS = {"trig", "nquads", "nq"}


class Durability(str, Enum):
    """How a clip written with `Store.append_clip` survives a killed process."""

    transaction = "transaction"  # committed (one transaction or one request) before append_clip returns
    clip_log = "clip-log"  # appended whole to the store directory's clip log, loaded in the background


# --- query results -------------------------------------------------------------------------------


@dataclass
class QueryResult:
    """A query answer, materialised, in rdflib terms: SELECT rows, an ASK boolean, or CONSTRUCT triples."""

    kind: str  # "select" | "ask" | "graph"
    variables: list[str] = field(default_factory=list)
    rows: list[tuple] = field(default_factory=list)  # rdflib terms, None where unbound
    boolean: bool | None = None
    triples: list[tuple] = field(default_factory=list)  # rdflib (s, p, o)

    def column(self, name: str) -> list:
        i = self.variables.index(name)
        return [r[i] for r in self.rows]

    def values(self) -> list[tuple]:
        """Rows as Python values: IRIs and strings as str, numbers as int/float, unbound as None."""
        return [tuple(term_value(t) for t in r) for r in self.rows]


def materialise(answer: Any, cancel: threading.Event | None = None) -> QueryResult:
    """A pyoxigraph answer read whole into a QueryResult; a set `cancel` stops between two
    solutions (an abandoned query)."""
    import pyoxigraph as ox

    from rsk.kb.rdf import to_rdflib

    if isinstance(answer, (ox.QueryBoolean, bool)):
        return QueryResult("ask", boolean=bool(answer))
    if isinstance(answer, ox.QuerySolutions):
        names = [v.value for v in answer.variables]
        width = range(len(names))
        rows = []
        for sol in answer:
            rows.append(tuple(to_rdflib(sol[i]) for i in width))
            if cancel is not None and cancel.is_set():
                break
        return QueryResult("select", variables=names, rows=rows)
    triples = []
    for t in answer:
        triples.append((to_rdflib(t.subject), to_rdflib(t.predicate), to_rdflib(t.object)))
        if cancel is not None and cancel.is_set():
            break
    return QueryResult("graph", triples=triples)


def syntax_message(exc: Exception, what: str = "query") -> str:
    """pyoxigraph's `error at L:C: msg` as `query:L:C: msg`."""
    msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    m = re.match(r"error at (\d+):(\d+): (.*)", msg)
    if m:
        return f"{what}:{m.group(1)}:{m.group(2)}: {m.group(3)}"
    return f"{what}: {msg}"


def run_with_timeout(fn: Callable[[threading.Event], Any], timeout: float | None) -> Any:
    """Run `fn(cancel)` in a worker thread; past `timeout` seconds abandon it (pyoxigraph drops
    the GIL while it evaluates) and set `cancel`, which stops it at its next solution."""
    cancel = threading.Event()
    if timeout is None:
        return fn(cancel)
    box: dict = {}

    def work():
        try:
            box["value"] = fn(cancel)
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=work, name="rsk-query", daemon=True)
    worker.start()
    worker.join(timeout)
    if worker.is_alive():
        cancel.set()
        raise QueryError(
            f"query ran past --timeout {timeout:g} s and was stopped "
            "(narrow it with --between/--at or LIMIT, or raise --timeout)"
        )
    if "error" in box:
        raise box["error"]
    return box["value"]


def trig_body(default: Sequence[str], graphs: dict[str, Sequence[str]]) -> str:
    """Join N-Triples statements (each `s p o`, no final dot) into one TriG/INSERT DATA body."""
    parts = [" .\n".join(default) + " .\n"] if default else []
    for g, lines in graphs.items():
        if lines:
            parts.append(f"GRAPH <{g}> {{\n" + " .\n".join(lines) + " .\n}\n")
    return "".join(parts)


# --- the protocol --------------------------------------------------------------------------------


class Store(ABC):
    """What every part of rsk needs from a store; a backend implements the abstract methods.

    location: where it is (a path, a URL, `:memory:`, a saved file's path); writable: False when
    opened read-only; persistent: whether writes outlive the process; durability: what
    `append_clip` guarantees (see `Durability`).
    """

    location: str = ""
    writable: bool = True
    persistent: bool = True  # False for a store in memory: its writes end with the process
    durability: Durability = Durability.transaction

    # --- writing ---------------------------------------------------------------------------

    @abstractmethod
    def write(self, body: str, *, clips: Sequence[ClipSpan] | None = None) -> None:
        """Store one TriG body in one transaction or request. `clips`: the clips it adds, which
        the time index takes in; None when unknown (the index is rebuilt when next asked)."""

    def append_clip(self, body: str, span: ClipSpan) -> None:
        """Store one clip's TriG body as `durability` says; the time index takes in its span."""
        self.write(body, clips=(span,))

    @abstractmethod
    def update(self, sparql: str, timeout: float | None = None) -> None:
        """Run a SPARQL update (the time index is rebuilt when next asked)."""

    @abstractmethod
    def load(self, data: bytes | str, fmt: str) -> None:
        """Bulk-load RDF text in one of FILE_FORMATS' formats (e.g. what another store's `dump`
        gives); the time index is rebuilt when next asked."""

    # --- reading ---------------------------------------------------------------------------

    @abstractmethod
    def query(self, sparql: str, timeout: float | None = None) -> QueryResult:
        """Answer a SPARQL query, materialised in rdflib terms."""

    def quads(self) -> Iterator[tuple]:
        """Every quad as rdflib terms `(s, p, o, g)`, g None for the default graph."""
        r = self.query("SELECT ?s ?p ?o ?g WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }")
        for s, p, o, g in r.rows:
            yield s, p, o, g

    def dump(self) -> bytes:
        """Every quad as N-Quads bytes (the fast way to copy a store into another or an engine)."""
        from rsk.kb.rdf import nt_term

        lines = []
        for s, p, o, g in self.quads():
            lines.append(f"{nt_term(s)} {nt_term(p)} {nt_term(o)}" + (f" {nt_term(g)} .\n" if g is not None else " .\n"))
        return "".join(lines).encode()

    def count(self) -> int:
        """How many quads the store holds."""
        r = self.query("SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }")
        return int(r.rows[0][0]) if r.rows and r.rows[0][0] is not None else 0

    @property
    def recovered_clips(self) -> int:
        """Clips an interrupted writer left in the store's clip log, loaded when it was opened (0
        for a store without a clip log)."""
        return 0

    # --- the time index ----------------------------------------------------------------------

    _index: TimeIndex | None = None
    changes: int = 0  # counts the writes, updates and loads through this object (what caches of it compare)

    @property
    def index(self) -> TimeIndex:
        """The clip intervals of this store, sorted (built once, then kept up to date)."""
        if self._index is None:
            self._index = self._build_index()
        return self._index

    def _build_index(self) -> TimeIndex:
        return TimeIndex.from_rows(self.query(TimeIndex.QUERY).rows)

    def _took(self, clips: Sequence[ClipSpan] | None) -> None:
        """Bring the time index up to date after a write that added `clips` (None: unknown)."""
        self.changes += 1
        if self._index is None:
            return
        if clips is None:
            self._index = None
        else:
            for span in clips:
                self._index.add(span.clip, span.start, span.end)

    # --- life cycle --------------------------------------------------------------------------

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --- the registry --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Backend:
    """One kind of store: `matches(spec)` says whether a spec names one; `opener` is
    `module:function`, imported only when used, called as `opener(spec, read_only=, durability=)`."""

    name: str
    matches: Callable[[str], bool]
    opener: str

    def open(self, spec: str, read_only: bool, durability: Durability | None) -> Store:
        module, _, function = self.opener.partition(":")
        return getattr(import_module(module), function)(spec, read_only=read_only, durability=durability)


def is_url(spec: Any) -> bool:
    return isinstance(spec, str) and spec.startswith(("http://", "https://"))


def is_saved_file(spec: str) -> bool:
    """A path to a saved graph: an existing file, or a new name with an RDF file suffix."""
    path = Path(spec)
    return path.is_file() or (not path.exists() and path.suffix.lstrip(".").lower() in FILE_FORMATS)


BACKENDS: list[Backend] = [
    Backend("memory", lambda spec: spec in ("", ":memory:"), "rsk.kb.graph.backends.memory:open_memory"),
    Backend("remote", is_url, "rsk.kb.graph.backends.remote:open_remote"),
    Backend("file", is_saved_file, "rsk.kb.graph.backends.memory:open_file"),
    Backend("embedded", lambda spec: True, "rsk.kb.graph.backends.embedded:open_directory"),
]


def register_backend(backend: Backend) -> None:
    """Add a backend, asked before the built-in ones (so it can claim, e.g., a URL scheme)."""
    BACKENDS.insert(0, backend)


def open_store(spec: "str | Path | Store | None" = None, *, read_only: bool = False,
               durability: Durability | str | None = None) -> Store:
    """The store a spec names, from the registry: None or ':memory:' (a new in-memory store), an
    http(s) SPARQL endpoint, a saved graph file (read into memory, read-only), or a store
    directory (created if new unless `read_only`; written through a live `rsk serve` when one
    holds it). `durability`: None for the backend's default (a clip log for a store directory
    opened for writing, else transactions). A Store is returned as it is."""
    if isinstance(spec, Store):
        return spec
    if durability is not None:
        try:
            durability = Durability(durability)
        except ValueError:
            raise UsageError(f"durability {durability!r}: use {', '.join(d.value for d in Durability)}") from None
    text = "" if spec is None else str(spec)
    for backend in BACKENDS:
        if backend.matches(text):
            return backend.open(text, read_only, durability)
    raise UsageError(f"{text}: no store backend takes this")  # pragma: no cover - 'embedded' takes all


def format_of(path: str | Path) -> str:
    """The RDF format of a saved file, from its suffix (UsageError when it has none rsk reads)."""
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix not in FILE_FORMATS:
        raise UsageError(
            f"{path}: unknown RDF file extension {('.' + suffix) if suffix else '(none)'} "
            "(use .ttl .trig .nq .nt .jsonld .rdf/.owl)"
        )
    return FILE_FORMATS[suffix]
