"""Where dynamic graphs live: an embedded pyoxigraph store on disk, or any SPARQL 1.1 endpoint.

    store = open_store("build/run.oxigraph"); store.write(body); store.query("SELECT ...")

A write is one TriG body (default-graph triples plus `GRAPH <g> { ... }` blocks, every term in
N-Triples form): the embedded store loads it in one transaction, a remote store sends it as one
`INSERT { ... } WHERE {}` request, so a clip is either stored whole or not at all.

A clip body written with `append_clip` to an on-disk store goes through its clip log instead
(`ClipLog`): appended whole to a segment file in the store directory, durable against a killed
process once the call returns, bulk-loaded into RocksDB in the background, and read back by
every query of this store object (each query loads what is pending first). RocksDB commits
about 40,000 to 80,000 quads a second here in transactions, and several times that in bulk
loads from two threads, so the log is what lets a store take thousands of clips a second.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import pyoxigraph as ox

from rsk.errors import GraphLoadError, QueryError, StoreError, UsageError

XSD = "http://www.w3.org/2001/XMLSchema#"

# --- N-Triples term writing: the hot path builds text, never rdflib or pyoxigraph objects ---------

_ESCAPE = re.compile(r'[\\"\n\r\t\x00-\x1f]')
_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape_char(m: re.Match) -> str:
    ch = m.group(0)
    return _ESCAPES.get(ch) or f"\\u{ord(ch):04X}"


def nt_string(text: str) -> str:
    """A plain xsd:string literal in N-Triples syntax."""
    return '"' + _ESCAPE.sub(_escape_char, text) + '"'


_DOUBLE = f'"^^<{XSD}double>'


def nt_double(value: float) -> str:
    value = float(value)
    if math.isfinite(value):  # the hot path
        return f'"{value!r}{_DOUBLE}'
    lex = "NaN" if value != value else "INF" if value > 0 else "-INF"
    return f'"{lex}{_DOUBLE}'


def nt_iri(iri: str) -> str:
    return f"<{iri}>"


def nt_term(term: Any) -> str:
    """Any rdflib or pyoxigraph term in N-Triples syntax."""
    from rdflib import BNode, Literal, URIRef

    if isinstance(term, (ox.NamedNode, ox.BlankNode, ox.Literal)):
        return str(term)
    if isinstance(term, URIRef):
        return f"<{term}>"
    if isinstance(term, BNode):
        return f"_:{term}"
    if isinstance(term, Literal):
        return term.n3()
    raise TypeError(f"not an RDF term: {term!r}")


def trig_body(default: Sequence[str], graphs: dict[str, Sequence[str]]) -> str:
    """Join N-Triples statements (each `s p o`, no final dot) into one TriG/INSERT DATA body."""
    parts = [" .\n".join(default) + " .\n"] if default else []
    for g, lines in graphs.items():
        if lines:
            parts.append(f"GRAPH <{g}> {{\n" + " .\n".join(lines) + " .\n}\n")
    return "".join(parts)


# --- query results -------------------------------------------------------------------------------


@dataclass
class QueryResult:
    """A query answer, materialised: SELECT rows, an ASK boolean, or CONSTRUCT triples."""

    kind: str  # "select" | "ask" | "graph"
    variables: list[str] = field(default_factory=list)
    rows: list[tuple] = field(default_factory=list)  # pyoxigraph terms or None (unbound)
    boolean: bool | None = None
    triples: list[ox.Triple] = field(default_factory=list)

    def column(self, name: str) -> list:
        i = self.variables.index(name)
        return [r[i] for r in self.rows]

    def values(self) -> list[tuple]:
        """Rows as Python values: IRIs and strings as str, numbers as int/float, unbound as None."""
        return [tuple(term_value(t) for t in r) for r in self.rows]

    def render(self, fmt: str = "table") -> str:
        if self.kind == "ask":
            if fmt == "json":
                return json.dumps({"head": {}, "boolean": self.boolean}) + "\n"
            return ("true" if self.boolean else "false") + "\n"
        if self.kind == "graph":
            return "".join(f"{t.subject} {t.predicate} {t.object} .\n" for t in self.triples)
        if fmt == "json":
            return _json_results(self) + "\n"
        if fmt == "csv":
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\r\n")
            w.writerow(self.variables)
            for r in self.rows:
                w.writerow(["" if t is None else t.value for t in r])
            return buf.getvalue()
        if fmt == "tsv":
            lines = ["\t".join("?" + v for v in self.variables)]
            lines += ["\t".join("" if t is None else str(t) for t in r) for r in self.rows]
            return "\n".join(lines) + "\n"
        if fmt == "table":
            return _table(self)
        raise UsageError(f"unknown result format {fmt!r} (use table, csv, tsv or json)")


def term_value(term: Any) -> Any:
    if term is None:
        return None
    if isinstance(term, ox.Literal):
        dt = term.datatype.value
        try:
            if dt in (XSD + "integer", XSD + "int", XSD + "long"):
                return int(term.value)
            if dt in (XSD + "double", XSD + "float", XSD + "decimal"):
                return float(term.value)
            if dt == XSD + "boolean":
                return term.value == "true"
        except ValueError:
            pass
        return term.value
    return term.value


def _json_term(t: Any) -> dict:
    if isinstance(t, ox.NamedNode):
        return {"type": "uri", "value": t.value}
    if isinstance(t, ox.BlankNode):
        return {"type": "bnode", "value": t.value}
    out = {"type": "literal", "value": t.value}
    if t.language:
        out["xml:lang"] = t.language
    elif t.datatype.value != XSD + "string":
        out["datatype"] = t.datatype.value
    return out


def _json_results(r: QueryResult) -> str:
    bindings = [
        {v: _json_term(t) for v, t in zip(r.variables, row) if t is not None} for row in r.rows
    ]
    return json.dumps({"head": {"vars": r.variables}, "results": {"bindings": bindings}})


def _short(t: Any) -> str:
    if t is None:
        return ""
    if isinstance(t, ox.Literal):
        if t.datatype.value in (XSD + "double", XSD + "float", XSD + "decimal"):
            try:
                return f"{round(float(t.value), 4):g}"
            except ValueError:
                return t.value
        return t.value
    if isinstance(t, ox.BlankNode):
        return f"_:{t.value}"
    v = t.value
    for prefix, ns in SHORT_PREFIXES.items():
        if v.startswith(ns):
            return f"{prefix}:{v[len(ns):]}"
    return f"<{v}>"


SHORT_PREFIXES = {
    "rs": "https://w3id.org/rsk/onto#",
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "rdfs": "http://www.w3.org/2000/01/rdf-schema#",
    "owl": "http://www.w3.org/2002/07/owl#",
    "xsd": XSD,
    "time": "http://www.w3.org/2006/time#",
    "prov": "http://www.w3.org/ns/prov#",
}


def _table(r: QueryResult) -> str:
    cells = [[_short(t) for t in row] for row in r.rows]
    widths = [len(v) for v in r.variables]
    for row in cells:
        widths = [max(w, len(c)) for w, c in zip(widths, row)]
    line = lambda vals: "  ".join(v.ljust(w) for v, w in zip(vals, widths)).rstrip()  # noqa: E731
    out = [line(r.variables), line(["-" * w for w in widths])]
    out += [line(row) for row in cells]
    out.append(f"({len(r.rows)} row{'s' if len(r.rows) != 1 else ''})")
    return "\n".join(out) + "\n"


def _materialise(answer: Any, cancel: threading.Event | None = None) -> QueryResult:
    """Read every answer; a set `cancel` stops between two solutions (an abandoned query)."""
    if isinstance(answer, ox.QueryBoolean) or isinstance(answer, bool):
        return QueryResult("ask", boolean=bool(answer))
    if isinstance(answer, ox.QuerySolutions):
        names = [v.value for v in answer.variables]
        width = range(len(names))
        rows = []
        for sol in answer:
            rows.append(tuple(sol[i] for i in width))
            if cancel is not None and cancel.is_set():
                break
        return QueryResult("select", variables=names, rows=rows)
    triples = []
    for t in answer:
        triples.append(t)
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


def _run_with_timeout(fn, timeout: float | None):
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


# --- stores --------------------------------------------------------------------------------------


class Store:
    """What the dynamic graph and the commands need from a store; see the two implementations."""

    location: str = ""
    writable: bool = True

    def write(self, body: str) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def query(self, sparql: str, timeout: float | None = None) -> QueryResult:  # pragma: no cover
        raise NotImplementedError

    def update(self, sparql: str, timeout: float | None = None) -> None:  # pragma: no cover
        raise NotImplementedError

    def quads(self) -> Iterator[ox.Quad]:
        """Every quad (default graph and named graphs), through one SELECT."""
        r = self.query("SELECT ?s ?p ?o ?g WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }")
        for s, p, o, g in r.rows:
            yield ox.Quad(s, p, o, g if g is not None else ox.DefaultGraph())

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --- the clip log: durable appends, loaded into the store in the background ---------------------

LOG_PREFIX = "rsk-pending-"  # segment files inside the store directory (RocksDB ignores them)
LOG_SUFFIX = ".trig"
END_MARK = b"# rsk-end\n"  # closes every appended body: a TriG comment, so segments parse as they are


def _segment_number(path: Path) -> int:
    return int(path.name[len(LOG_PREFIX):-len(LOG_SUFFIX)])


def pending_segments(directory: Path) -> list[Path]:
    """The clip-log segments not yet loaded into the store at `directory`, oldest first."""
    try:
        found = [p for p in directory.iterdir() if p.name.startswith(LOG_PREFIX) and p.name.endswith(LOG_SUFFIX)]
    except OSError:
        return []
    return sorted((p for p in found if p.name[len(LOG_PREFIX):-len(LOG_SUFFIX)].isdigit()), key=_segment_number)


def _complete_part(data: bytes) -> bytes:
    """The bodies of a segment up to its last end mark: a torn tail (a killed write) is dropped."""
    cut = data.rfind(b"\n" + END_MARK)  # a mark starts a line: no literal holds a raw newline
    return data[: cut + 1 + len(END_MARK)] if cut >= 0 else b""


@dataclass
class Recovery:
    """What opening a store found in its clip log: bodies of a killed run, loaded on open."""

    segments: int = 0
    bodies: int = 0
    torn_bytes: int = 0  # an incomplete last write, dropped
    set_aside: int = 0  # records of this open that did not parse (kb.graph.clip_log_recovery)
    rejected: list[str] = field(default_factory=list)  # every set-aside file in the store, reported on each open


class ClipLog:
    """Write-behind for one on-disk store: each body is appended whole (with an end mark) to a
    segment file in the store directory with one `write()`, which a killed process cannot undo;
    full segments are bulk-loaded into RocksDB by `workers` background threads (pyoxigraph
    releases the GIL), then deleted. `sync()` loads everything pending and waits: every query
    calls it first, so readers in this process see every clip appended before.

    A segment is handed to the loaders when it holds `batch` bodies, or `delay` seconds after
    its first body while a loader is idle, so a live camera's clips reach RocksDB (where `rsk
    serve` or the next open finds them) within about `delay` seconds, and a fast producer gets
    big batches. At
    most `workers + 1` segments wait in memory; a producer faster than the loaders then waits.
    A store reopened after a crash loads what the log still holds (`Recovery`): bodies are
    replayed whole or not at all, and replaying one already loaded changes nothing, because clip
    bodies hold IRIs and literals only (no blank nodes).

    Bodies are loaded with pyoxigraph's `lenient` parsing (syntax is checked, IRI and literal
    contents are not: about 10 % faster): they must come from rsk's own writers, as
    `DynamicGraph.add_clip`'s do (base IRI and tokens validated, literals escaped).
    """

    def __init__(self, store: ox.Store, directory: Path, *, batch: int = 8000, delay: float = 0.2,
                 workers: int = 2, min_piece: int = 1000):
        from concurrent.futures import ThreadPoolExecutor

        self.store, self.directory = store, directory
        self.batch, self.delay, self.workers, self.min_piece = batch, delay, workers, min_piece
        self._lock = threading.Condition()
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="rsk-clip-log")
        self._inflight: dict[Path, int] = {}  # segments handed to the loaders -> pieces not yet loaded
        self._error: BaseException | None = None
        existing = pending_segments(directory)
        self._number = _segment_number(existing[-1]) + 1 if existing else 0
        self._fd: int | None = None
        self._parts: list[bytes] = []
        self._opened_at = 0.0
        self._closed = False
        self._timer = threading.Thread(target=self._tick, name="rsk-clip-log-timer", daemon=True)
        self._timer.start()

    # --- producer side -------------------------------------------------------------------

    def append(self, body: str) -> None:
        data = body.encode() + (END_MARK if body.endswith("\n") else b"\n" + END_MARK)
        with self._lock:
            self._raise_error()
            if self._fd is None:
                path = self._path(self._number)
                try:
                    self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
                except OSError as exc:
                    raise StoreError(f"{self.directory}: cannot write the clip log ({exc.strerror})") from None
                self._opened_at = time.monotonic()
            offset = os.lseek(self._fd, 0, os.SEEK_END)
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(self._fd, view):]
            except OSError as exc:
                try:  # no half body left between whole ones (recovery keeps up to the last end mark)
                    os.ftruncate(self._fd, offset)
                except OSError:
                    pass
                raise StoreError(f"{self.directory}: clip log write failed ({exc.strerror}); "
                                 "every clip before this one is kept") from None
            self._parts.append(data)
            if len(self._parts) >= self.batch:
                while len(self._inflight) > self.workers and self._error is None:
                    self._lock.wait()  # back-pressure: bounded memory
                self._rotate()

    def sync(self) -> None:
        """Load every appended body into the store and wait for it."""
        with self._lock:
            self._rotate()
            while self._inflight and self._error is None:
                self._lock.wait()
            self._raise_error()

    def close(self) -> None:
        try:
            self.sync()
        finally:
            with self._lock:
                self._closed = True
                self._lock.notify_all()
            self._pool.shutdown(wait=True)
            self.store = None  # type: ignore[assignment]  # so the store's lock goes with its owner

    # --- internals ------------------------------------------------------------------------

    def _path(self, number: int) -> Path:
        return self.directory / f"{LOG_PREFIX}{number:08d}{LOG_SUFFIX}"

    def _raise_error(self) -> None:
        if self._error is not None:
            raise StoreError(f"{self.directory}: loading the clip log failed ({self._error}); the clips are "
                             f"kept in {LOG_PREFIX}*{LOG_SUFFIX} and load when the store is next opened")

    def _rotate(self) -> None:  # holds the lock
        if self._fd is None:
            return
        os.close(self._fd)
        path, parts = self._path(self._number), self._parts
        self._fd, self._parts = None, []
        self._number += 1
        # A segment is loaded in up to `workers` pieces at once (each piece whole bodies, none
        # under `min_piece`), so a lone segment, e.g. the last one before a query, uses every
        # loader; its file goes once every piece is in the store.
        step = -(-len(parts) // max(1, min(self.workers, len(parts) // self.min_piece)))
        pieces = [b"".join(parts[i:i + step]) for i in range(0, len(parts), step)]
        self._inflight[path] = len(pieces)
        for piece in pieces:
            self._pool.submit(self._load, path, piece)

    def _load(self, path: Path, data: bytes) -> None:
        try:
            self.store.bulk_load(data, ox.RdfFormat.TRIG, lenient=True)
        except BaseException as exc:  # kept for the producer; the segment file stays for recovery
            with self._lock:  # without its traceback, whose frames hold the segment's bytes
                self._error = self._error or exc.with_traceback(None)
        finally:
            with self._lock:
                self._inflight[path] -= 1
                if not self._inflight[path]:
                    del self._inflight[path]
                    if self._error is None:
                        path.unlink(missing_ok=True)
                self._lock.notify_all()

    def _tick(self) -> None:
        with self._lock:
            while not self._closed:
                self._lock.wait(self.delay / 2)
                if (self._fd is not None and sum(self._inflight.values()) < self.workers
                        and time.monotonic() - self._opened_at >= self.delay and self._error is None):
                    self._rotate()

    # --- recovery ------------------------------------------------------------------------

    @staticmethod
    def recover(store: ox.Store, directory: Path) -> Recovery:
        """Load what a killed writer left in the clip log, then delete it (idempotent)."""
        report = Recovery()
        for path in pending_segments(directory):
            data = path.read_bytes()
            part = _complete_part(data)
            report.torn_bytes += len(data) - len(part)
            try:
                if part:
                    ox.Store().bulk_load(part, ox.RdfFormat.TRIG, lenient=True)  # parses? nothing loaded yet
            except SyntaxError:  # record by record: every valid one loaded, the others set aside
                from rsk.kb.graph.clip_log_recovery import replay

                loaded, aside = replay(store, path, part, END_MARK)
                report.segments += 1
                report.bodies += loaded
                report.set_aside += aside
                path.unlink()
                continue
            if part:
                store.bulk_load(part, ox.RdfFormat.TRIG, lenient=True)
            report.segments += 1
            report.bodies += part.count(b"\n" + END_MARK)
            path.unlink()
        return report


class EmbeddedStore(Store):
    """A pyoxigraph store: on disk at `path` (RocksDB; one writer per directory), or in memory.

    On disk, `append_clip` goes through the store's `ClipLog` (write-behind, crash-safe; set
    `clip_log=False` for one RocksDB transaction per clip instead); `write` is one transaction.
    Opening a store loads what a killed writer left in its clip log (`self.recovery`); a
    read-only open does that too when no writer holds the store.
    """

    def __init__(self, path: str | Path | None = None, read_only: bool = False, *, clip_log: bool = True):
        self.path = Path(path) if path is not None else None
        self.location = str(path) if path is not None else ":memory:"
        self.writable = not read_only
        self.log: ClipLog | None = None
        self.recovery: Recovery | None = None
        if self.path is None:
            self.ox = ox.Store()
            return
        if self.path.exists() and not self.path.is_dir():
            raise StoreError(f"{path}: is a file, not a store directory (give a directory path)")
        if self.path.is_dir() and any(self.path.iterdir()) and not (self.path / "CURRENT").exists():
            raise StoreError(
                f"{path}: not an rsk/Oxigraph store (no RocksDB CURRENT file); "
                "give an empty or new directory, or an existing store"
            )
        if read_only and not (self.path / "CURRENT").exists():
            raise GraphLoadError(f"{path}: no store there (create one with `rsk merge {path} FILE`)")
        if read_only and pending_segments(self.path):
            self._recover_unlocked()
        try:
            self.ox = ox.Store.read_only(str(self.path)) if read_only else ox.Store(str(self.path))
        except OSError as exc:
            raise self._open_error(exc) from None
        if not read_only:
            self.recovery = ClipLog.recover(self.ox, self.path)
            if clip_log:
                self.log = ClipLog(self.ox, self.path)
        self._note_set_aside()

    def _note_set_aside(self) -> None:
        """Every open of a store with set-aside clip-log records says so, until they are moved out."""
        from rsk.kb.graph.clip_log_recovery import note_set_aside

        found = note_set_aside(self.path)
        if found:
            self.recovery = self.recovery or Recovery()
            self.recovery.rejected = [s.line() for s in found]

    def _open_error(self, exc: OSError) -> StoreError:
        text = str(exc)
        if "lock" in text.lower():
            return StoreError(
                f"{self.path}: store is locked by another process (an `rsk caption` writing to it?); "
                "stop it, or read the store with `rsk sparql`/`rsk serve`, which open it read-only"
            )
        return StoreError(f"{self.path}: cannot open store ({text.splitlines()[0]})")

    def _recover_unlocked(self) -> None:
        """A read-only open of a store whose writer was killed: load its clip log first, when no
        other process holds the store (a live writer loads its own log)."""
        try:
            writer = ox.Store(str(self.path))
        except OSError as exc:
            if "lock" in str(exc).lower():
                return
            raise self._open_error(exc) from None
        try:
            self.recovery = ClipLog.recover(writer, self.path)
            writer.flush()
        finally:
            del writer  # releases the RocksDB lock

    def sync(self) -> None:
        """Everything appended through the clip log is in RocksDB once this returns."""
        if self.log is not None:
            self.log.sync()

    def append_clip(self, body: str) -> None:
        """One clip's TriG body, durable once this returns: through the clip log on disk, else
        one transaction."""
        if self.log is None:
            self.write(body)
            return
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot write")
        self.log.append(body)

    def write(self, body: str) -> None:
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot write")
        try:
            self.ox.load(body, ox.RdfFormat.TRIG)
        except SyntaxError as exc:  # our own serialisation: a bug, but say where
            raise StoreError(f"{self.location}: rejected a write: {exc}") from None
        except OSError as exc:
            raise StoreError(f"{self.location}: write failed ({exc})") from None

    def query(self, sparql: str, timeout: float | None = None) -> QueryResult:
        self.sync()

        def run(cancel):
            try:
                return _materialise(self.ox.query(sparql), cancel)
            except SyntaxError as exc:
                raise QueryError(syntax_message(exc)) from None
            except OSError as exc:
                raise QueryError(f"query failed: {exc}") from None

        return _run_with_timeout(run, timeout)

    def update(self, sparql: str, timeout: float | None = None) -> None:
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot run an update")
        self.sync()

        def run(cancel):
            try:
                self.ox.update(sparql)
            except SyntaxError as exc:
                raise QueryError(syntax_message(exc, "update")) from None

        _run_with_timeout(run, timeout)

    def quads(self) -> Iterator[ox.Quad]:
        self.sync()
        return iter(self.ox)

    def quads_for(self, s=None, p=None, o=None, g=None) -> Iterator[ox.Quad]:
        self.sync()
        return self.ox.quads_for_pattern(s, p, o, g)

    def load_file(self, path: Path, fmt: ox.RdfFormat) -> None:
        self.ox.load(path=str(path), format=fmt)

    def __len__(self) -> int:
        self.sync()
        return len(self.ox)

    def close(self) -> None:
        if self.ox is None:
            return
        try:
            if self.log is not None:
                log, self.log = self.log, None
                log.close()  # raises StoreError if a load failed: its segment stays for the next open
        finally:
            if self.path is not None and self.writable:
                try:
                    self.ox.flush()
                except OSError:
                    pass
            self.ox = None  # type: ignore[assignment]  # releases the RocksDB lock once collected


@dataclass
class Endpoints:
    query: str
    update: str


def endpoints_for(url: str) -> Endpoints:
    """Guess the query and update URLs of a server from the one URL a user gives.

    `http://h:7878` or `.../query` (Oxigraph, Fuseki `/ds/query`): `.../query` + `.../update`;
    `.../sparql` (Virtuoso, GraphDB, QLever, Neptune): the same URL for both.
    """
    u = url.rstrip("/")
    path = urllib.parse.urlsplit(u).path
    if u.endswith("/query"):
        return Endpoints(u, u[: -len("/query")] + "/update")
    if u.endswith("/sparql") or u.endswith("/sparql-auth"):
        return Endpoints(u, u)
    if path in ("", "/") or "/" not in path.strip("/"):
        return Endpoints(u + "/query", u + "/update")
    return Endpoints(u, u)


# URL-encoded form POSTs are the one SPARQL 1.1 Protocol binding every server takes (Virtuoso 7
# does not read a raw application/sparql-query body).
_FORM = "application/x-www-form-urlencoded"


def _form(name: str, text: str) -> bytes:
    return urllib.parse.urlencode({name: text}).encode()


DEFAULT_GRAPH_STANDIN = "urn:rsk:default-graph"


class RemoteStore(Store):
    """A SPARQL 1.1 Protocol endpoint; each write is ONE `INSERT { ... } WHERE {}` request with GRAPH blocks.

    Connection failures, time-outs and 5xx answers are retried `retries` times with exponential
    backoff, then raise StoreError; a rejected request (4xx) fails at once. A write that fails
    leaves the store as it was, and every earlier write stays there.
    """

    def __init__(
        self,
        url: str,
        update_url: str | None = None,
        *,
        timeout: float = 30.0,
        retries: int = 3,
        backoff: float = 0.2,
        read_only: bool = False,
        default_graph: str | None = None,
        headers: dict[str, str] | None = None,
    ):
        ends = endpoints_for(url)
        self.headers = dict(headers or {})  # e.g. the token of a served store's private endpoint
        self.query_url = ends.query
        self.update_url = update_url or ends.update
        self.location = url
        self.timeout = timeout
        self.retries = retries
        self.backoff = backoff
        self.writable = not read_only
        self.default_graph = default_graph

    def _request(self, url: str, data: bytes, content_type: str, accept: str, timeout: float) -> bytes:
        last = ""
        for attempt in range(self.retries + 1):
            req = urllib.request.Request(
                url, data=data, method="POST",
                headers={"Content-Type": content_type, "Accept": accept, "User-Agent": "rsk", **self.headers},
            )
            try:
                with urllib.request.urlopen(req, timeout=timeout) as resp:
                    return resp.read()
            except urllib.error.HTTPError as exc:
                detail = exc.read().decode("utf-8", "replace").strip().splitlines()
                last = f"HTTP {exc.code} {detail[0][:200] if detail else exc.reason}"
                if exc.code < 500:
                    raise QueryError(f"{url}: {last}") from None
            except (urllib.error.URLError, TimeoutError, ConnectionError, OSError) as exc:
                reason = getattr(exc, "reason", exc)
                last = f"{type(reason).__name__}: {reason}" if str(reason) else type(reason).__name__
            if attempt < self.retries:
                time.sleep(self.backoff * (2**attempt))
        raise StoreError(
            f"{url}: no answer after {self.retries + 1} tries ({last}); "
            "is the server running? nothing of this request was written"
        )

    def write(self, body: str) -> None:
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot write")
        # INSERT { } WHERE { } rather than INSERT DATA: the same one request, and Virtuoso
        # refuses blank nodes (OWL-Time positions, G_e restrictions) inside INSERT DATA.
        try:
            self._request(self.update_url, self._insert(body), _FORM, "*/*", self.timeout)
        except QueryError as exc:
            if self.default_graph is None and "default graph" in str(exc).lower():
                # Virtuoso has no writable default graph; its query default graph is the union
                # of all graphs, so metadata written to a named graph reads the same.
                self.default_graph = DEFAULT_GRAPH_STANDIN
                return self.write(body)
            raise StoreError(f"endpoint refused a write: {exc}") from None

    def _insert(self, body: str) -> bytes:
        if self.default_graph is not None:
            cut = 0 if body.startswith("GRAPH <") else body.find("\nGRAPH <") + 1
            if cut == 0 and not body.startswith("GRAPH <"):
                cut = len(body)
            if cut:
                body = f"GRAPH <{self.default_graph}> {{\n{body[:cut]}}}\n{body[cut:]}"
        return _form("update", "INSERT {\n" + body + "} WHERE {}\n")

    def update(self, sparql: str, timeout: float | None = None) -> None:
        if not self.writable:
            raise StoreError(f"{self.location}: opened read-only, cannot run an update")
        self._request(self.update_url, _form("update", sparql), _FORM, "*/*", timeout or self.timeout)

    def query(self, sparql: str, timeout: float | None = None) -> QueryResult:
        accept = "application/sparql-results+json, application/n-triples;q=0.9"
        try:
            raw = self._request(self.query_url, _form("query", sparql), _FORM, accept, timeout or self.timeout)
        except StoreError as exc:
            if timeout is not None and "timed out" in str(exc).lower():
                raise QueryError(f"query ran past --timeout {timeout:g} s at {self.location}") from None
            raise GraphLoadError(str(exc)) from None
        text = raw.lstrip()
        try:
            if text.startswith(b"{"):
                result = _materialise(ox.parse_query_results(raw, ox.QueryResultsFormat.JSON))
                if result.variables == ["__ASK_RETVAL"]:  # Virtuoso answers ASK as a one-cell table
                    return QueryResult("ask", boolean=bool(result.rows and term_value(result.rows[0][0])))
                return result
            try:
                return QueryResult("graph", triples=[q.triple for q in ox.parse(raw, ox.RdfFormat.N_TRIPLES)])
            except SyntaxError:
                return QueryResult(
                    "graph", triples=[q.triple for q in ox.parse(raw, ox.RdfFormat.TURTLE)]
                )
        except (SyntaxError, ValueError, OSError) as exc:  # a web page, an error page, a truncated answer
            head = text[:60].decode("utf-8", "replace").splitlines()[0] if text else "(empty)"
            raise GraphLoadError(f"{self.query_url}: did not answer with SPARQL results ({head!r}...: "
                                 f"{str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__}); "
                                 "is it a SPARQL endpoint?") from None


def is_url(spec: str | Path | None) -> bool:
    return isinstance(spec, str) and spec.startswith(("http://", "https://"))


def open_store(spec: str | Path | Store | None = None, read_only: bool = False) -> Store:
    """A store to write to: None (in memory), a directory (created if new), or an endpoint URL."""
    if isinstance(spec, Store):
        return spec
    if spec is None:
        return EmbeddedStore(None)
    if is_url(spec):
        return RemoteStore(str(spec), read_only=read_only)
    served = served_endpoint(Path(spec))
    if served is not None:
        return RemoteStore(served.url, read_only=read_only, headers=served.headers)
    return EmbeddedStore(Path(spec), read_only=read_only)


def served_endpoint(path: Path):
    """The checked private endpoint (`Served`: url, headers) of a live `rsk serve` on this store
    directory, if one is running. The server then holds the store's only writer lock, so writers
    and readers go through it."""
    from rsk.kb.graph.serve import served_remote

    return served_remote(path) if path.is_dir() else None


def load_source(spec: str | Path | Store) -> Store:
    """A store to read from: a saved file (any RDF format), a store directory or an endpoint URL."""
    from rsk.kb.graph.sources import load_source as _load

    return _load(spec)
