"""The in-memory store backend: Oxigraph in memory, for a run that is not kept and for saved files.

    store = open_store(None); store = open_store("run.trig")   # a saved file, read-only

A saved graph file (any RDF format rsk reads) is parsed by Oxigraph into one of these: seconds for a
one-hour stream, where rdflib takes a minute. It is opened read-only, since a write to the copy in
memory would be lost; syntax errors name the file and line.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, Sequence

import pyoxigraph as ox

from rsk.errors import GraphLoadError, QueryError, StoreError, UsageError
from rsk.kb.graph.store import (
    FILE_FORMATS,
    Durability,
    QueryResult,
    Store,
    format_of,
    materialise,
    run_with_timeout,
    syntax_message,
)
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex
from rsk.kb.rdf import RDF_NS, RS_NS, ox_format, to_rdflib
from rsk.kb.safe_parse import read_graph_file

_TYPE = ox.NamedNode(RDF_NS + "type")
_CLIP, _START, _END = (ox.NamedNode(RS_NS + n) for n in ("Clip", "startSeconds", "endSeconds"))


class MemoryStore(Store):
    """Quads in an Oxigraph store in memory; `saved_file` is the file it was read from, if any."""

    persistent = False

    def __init__(self, *, read_only: bool = False, location: str = ":memory:", saved_file: Path | None = None):
        self.location = location
        self.writable = not read_only
        self.durability = Durability.transaction
        self.saved_file = saved_file
        self._ox = self._open()

    def _open(self) -> ox.Store:
        return ox.Store()

    def _sync(self) -> None:
        """Everything written is readable once this returns (a clip log loads what is pending)."""

    def _refuse(self, what: str) -> None:
        if self.writable:
            return
        if self.saved_file is not None:
            raise UsageError(f"{self.saved_file}: {what} on a saved file would be lost; load it into a store "
                             f"first (rsk merge {self.saved_file} -o STORE_DIR) and {what} that")
        raise StoreError(f"{self.location}: opened read-only, cannot {what}")

    # --- writing ---------------------------------------------------------------------------

    def write(self, body: str, *, clips: Sequence[ClipSpan] | None = None) -> None:
        self._refuse("write")
        try:
            self._ox.load(body, ox.RdfFormat.TRIG)
        except SyntaxError as exc:  # our own serialisation: a bug, but say where
            raise StoreError(f"{self.location}: rejected a write: {exc}") from None
        except OSError as exc:
            raise StoreError(f"{self.location}: write failed ({exc})") from None
        self._took(clips)

    def update(self, sparql: str, timeout: float | None = None) -> None:
        self._refuse("update")
        self._sync()

        def run(cancel):
            try:
                self._ox.update(sparql)
            except SyntaxError as exc:
                raise QueryError(syntax_message(exc, "update")) from None

        try:
            run_with_timeout(run, timeout)
        finally:
            self._index = None
            self.changes += 1

    def load(self, data: bytes | str, fmt: str) -> None:
        self._refuse("load")
        self._sync()
        try:
            self._ox.bulk_load(data, ox_format(fmt))
        except SyntaxError as exc:
            raise StoreError(f"{self.location}: rejected a load: {exc}") from None
        finally:
            self._index = None
            self.changes += 1

    def read_file(self, path: Path) -> None:
        """Parse one saved graph into this store; GraphLoadError names the file and line."""
        read_graph_file(self._ox, path, ox_format(format_of(path)))
        self._index = None
        self.changes += 1

    # --- reading ---------------------------------------------------------------------------

    def query(self, sparql: str, timeout: float | None = None) -> QueryResult:
        self._sync()

        def run(cancel):
            try:
                return materialise(self._ox.query(sparql), cancel)
            except SyntaxError as exc:
                raise QueryError(syntax_message(exc)) from None
            except OSError as exc:
                raise QueryError(f"query failed: {exc}") from None

        return run_with_timeout(run, timeout)

    def quads(self) -> Iterator[tuple]:
        self._sync()
        for q in self._ox:
            yield to_rdflib(q.subject), to_rdflib(q.predicate), to_rdflib(q.object), to_rdflib(q.graph_name)

    def dump(self) -> bytes:
        self._sync()
        return self._ox.dump(format=ox.RdfFormat.N_QUADS)

    def count(self) -> int:
        self._sync()
        return len(self._ox)

    def __len__(self) -> int:
        return self.count()

    def _build_index(self) -> TimeIndex:
        """Two index scans of the default graph, which skip SPARQL's join and row objects."""
        self._sync()
        default = ox.DefaultGraph()
        is_clip = {q.subject for q in self._ox.quads_for_pattern(None, _TYPE, _CLIP, default)}
        ends = {q.subject: q.object.value for q in self._ox.quads_for_pattern(None, _END, None, default)}
        spans = []
        for q in self._ox.quads_for_pattern(None, _START, None, default):
            c = q.subject
            if c in is_clip and c in ends:
                spans.append(ClipSpan(c.value, float(q.object.value), float(ends[c])))
        return TimeIndex(spans)

    def close(self) -> None:
        self._ox = None  # type: ignore[assignment]


def open_memory(spec: str, *, read_only: bool = False, durability: Durability | None = None) -> MemoryStore:
    if durability is Durability.clip_log:
        raise UsageError("a clip log needs a store directory; an in-memory store takes each clip in a transaction")
    return MemoryStore(read_only=read_only)


def open_file(spec: str, *, read_only: bool = True, durability: Durability | None = None) -> MemoryStore:
    """A saved graph file read into memory; always read-only (a write to the copy would be lost)."""
    path = Path(spec)
    known = path.suffix.lstrip(".").lower() in FILE_FORMATS
    if not read_only and not (known and path.is_file()):
        what = "is a file" if path.is_file() else "names a graph file"
        raise StoreError(f"{path}: {what}, not a store directory (give a directory path; "
                         "a graph file is written with --out or `rsk merge -o FILE`)")
    if not path.exists():
        raise GraphLoadError(f"{path}: no such file or store directory")
    store = MemoryStore(location=str(path), saved_file=path)
    store.read_file(path)
    store.writable = False
    return store
