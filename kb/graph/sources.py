"""Reading, querying, merging and summarising any SOURCE: a saved graph, a store, an endpoint.

    store = load_source("run.trig"); result = sparql(store, "SELECT ...", between=(3, 5))

A SOURCE is a saved file in any RDF format (ttl, trig, nq, nt, json-ld, rdf/owl), an embedded
store directory (opened read-only, so a running writer is not disturbed) or an http(s) SPARQL
endpoint. Saved files are parsed into an in-memory Oxigraph store.
"""
from __future__ import annotations

import itertools
import json
import os
import re
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import pyoxigraph as ox

from rsk.errors import GraphLoadError, QueryError, StoreError, UsageError
from rsk.kb.safe_parse import load_oxigraph
from rsk.kb.graph.store import (
    EmbeddedStore,
    QueryResult,
    RemoteStore,
    served_endpoint,
    Store,
    is_url,
    open_store,
    trig_body,
)
from rsk.kb.graph.sparql_limits import check_query, check_timeout
from rsk.kb.graph.timeindex import RS, TimeIndex, bind_graphs, store_stamp, strip_opaque

FORMATS = {
    "ttl": ox.RdfFormat.TURTLE,
    "turtle": ox.RdfFormat.TURTLE,
    "trig": ox.RdfFormat.TRIG,
    "nq": ox.RdfFormat.N_QUADS,
    "nquads": ox.RdfFormat.N_QUADS,
    "nt": ox.RdfFormat.N_TRIPLES,
    "jsonld": ox.RdfFormat.JSON_LD,
    "json-ld": ox.RdfFormat.JSON_LD,
    "json": ox.RdfFormat.JSON_LD,
    "rdf": ox.RdfFormat.RDF_XML,
    "owl": ox.RdfFormat.RDF_XML,
    "xml": ox.RdfFormat.RDF_XML,
}
# The formats rsk writes; trig and nquads keep the clip graphs, the others flatten them.
EMIT_FORMATS = ("ttl", "trig", "nquads", "nt", "json-ld")
KEEPS_GRAPHS = {"trig", "nquads", "nq"}

PREFIXES = {
    "rs": RS,
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "rdfs": "http://www.w3.org/2000/01/rdf-schema#",
    "owl": "http://www.w3.org/2002/07/owl#",
    "xsd": "http://www.w3.org/2001/XMLSchema#",
    "time": "http://www.w3.org/2006/time#",
    "prov": "http://www.w3.org/ns/prov#",
    "skos": "http://www.w3.org/2004/02/skos/core#",
}


def format_of(path: str | Path) -> ox.RdfFormat:
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix not in FORMATS:
        raise UsageError(
            f"{path}: unknown RDF file extension {('.' + suffix) if suffix else '(none)'} "
            "(use .ttl .trig .nq .nt .jsonld .rdf/.owl)"
        )
    return FORMATS[suffix]


def load_file(path: Path, into: EmbeddedStore | None = None) -> EmbeddedStore:
    """Parse one saved graph into an (in-memory) store; syntax errors name the line."""
    fmt = format_of(path)
    store = into or EmbeddedStore(None)
    if not path.exists():
        raise GraphLoadError(f"{path}: no such file")
    try:
        load_oxigraph(store.ox, path, fmt)  # bounded: entities, nesting, bytes, triples; nothing fetched
    except SyntaxError as exc:
        where = ""
        if exc.lineno:
            where = f":{exc.lineno}" + (f":{exc.offset}" if exc.offset else "")
        msg = str(exc.args[0] if exc.args else exc).split(":", 1)[-1].strip()
        msg = msg.replace("\r", "\\r").replace("\n", "\\n")  # a quoted control character stays on the line
        raise GraphLoadError(f"{path}{where}: not valid {fmt.name}: {msg} (fix the file)") from None
    except (OSError, ValueError) as exc:
        raise GraphLoadError(f"{path}: cannot read ({exc})") from None
    return store


def load_source(spec: str | Path | Store) -> Store:
    """A store to read: file -> in memory; directory -> embedded read-only; URL -> endpoint."""
    if isinstance(spec, Store):
        return spec
    if is_url(spec):
        return RemoteStore(str(spec), read_only=True)
    path = Path(spec)
    served = served_endpoint(path)
    if served is not None:
        return RemoteStore(served.url, read_only=True, headers=served.headers)
    if path.is_dir():
        if not (path / "CURRENT").exists():
            raise GraphLoadError(
                f"{path}: a directory but not an rsk/Oxigraph store (no RocksDB CURRENT file)"
            )
        try:
            return EmbeddedStore(path, read_only=True)
        except StoreError as exc:
            raise GraphLoadError(str(exc)) from None
    if not path.exists():
        raise GraphLoadError(f"{path}: no such file or store directory")
    return load_file(path)


# --- serialisation -------------------------------------------------------------------------------


def serialize(store: Store, fmt: str) -> bytes:
    """The whole store in `fmt`: trig/nquads keep named graphs; ttl, nt and json-ld merge them
    into one graph (each event keeps its clip through rs:observedIn, each clip its times)."""
    fmt = {"nq": "nquads", "jsonld": "json-ld", "turtle": "ttl"}.get(fmt, fmt)
    if fmt not in EMIT_FORMATS:
        raise UsageError(f"unknown RDF format {fmt!r} (use {', '.join(EMIT_FORMATS)})")
    rdf_format = FORMATS[fmt]
    quads = store.quads()
    if fmt in KEEPS_GRAPHS:
        data: Iterable = quads
    else:
        seen: set = set()
        data = []
        for q in quads:
            t = q.triple
            if t not in seen:
                seen.add(t)
                data.append(t)
    prefixes = PREFIXES if rdf_format in (ox.RdfFormat.TURTLE, ox.RdfFormat.TRIG) else None
    return ox.serialize(data, format=rdf_format, prefixes=prefixes)


# --- sparql --------------------------------------------------------------------------------------

_UPDATE = re.compile(
    r"^\s*(?:(?:PREFIX\s+[\w.-]*:|BASE)\s*)*"
    r"(INSERT|DELETE|LOAD|CLEAR|CREATE|DROP|COPY|MOVE|ADD|WITH)\b",
    re.I,
)


def is_update(query: str) -> bool:
    """Whether the text is a SPARQL update (looked at past PREFIX/BASE, strings and comments)."""
    return bool(_UPDATE.match(strip_opaque(query)))


INDEX_CACHE = "rsk-time-index.bin"


def time_index(store: Store) -> TimeIndex:
    """The store's time index, cached on the store object. For a store directory it is also
    cached in a file inside it (RocksDB ignores files it did not write), valid while the store's
    data files are unchanged: a cold reader of a finished run skips the scan over every clip."""
    index = getattr(store, "_rsk_time_index", None)
    if index is not None:
        return index
    cache = stamp = None
    if isinstance(store, EmbeddedStore) and store.path is not None:
        cache, stamp = store.path / INDEX_CACHE, store_stamp(store.path)
        if stamp is not None:
            index = TimeIndex.load(cache, stamp)
    if index is None:
        index = TimeIndex.from_store(store)
        if cache is not None and stamp is not None and stamp == store_stamp(store.path):
            try:
                index.save(cache, stamp)
            except OSError:  # a read-only directory: just no cache
                pass
    store._rsk_time_index = index  # type: ignore[attr-defined]
    return index


def sparql(
    store: Store,
    query: str,
    *,
    at: float | None = None,
    between: tuple[float, float] | None = None,
    timeout: float | None = None,
    allow_update: bool = False,
    allow_service: bool = False,
) -> QueryResult | None:
    """Run one SPARQL query (or, when allowed, an update) with the time window bound to ?g."""
    if at is not None and between is not None:
        raise UsageError("give --at or --between, not both")
    check_timeout(timeout)
    check_query(query, allow_service=allow_service)
    if is_update(query):
        if not allow_update:
            raise QueryError("this is a SPARQL update; rsk sparql is read-only unless --allow-update")
        if at is not None or between is not None:
            raise UsageError("--at/--between apply to queries, not updates")
        if isinstance(store, EmbeddedStore) and store.path is None:
            raise UsageError(
                "an update on a saved file would be lost; load it into a store first "
                "(rsk merge STORE_DIR FILE) and update that"
            )
        store.update(query, timeout=timeout)
        return None
    if at is not None or between is not None:
        index = time_index(store)
        graphs = index.at(at) if at is not None else index.between(*between)  # type: ignore[misc]
        query = bind_graphs(query, graphs)
    return store.query(query, timeout=timeout)


# --- merge ---------------------------------------------------------------------------------------


@dataclass
class MergeReport:
    out: str
    sources: int
    quads: int
    runs: int
    clips: int
    skipped: list[str] = field(default_factory=list)  # run IRIs OUT already held, not copied again


def merge(out: str | Path, sources: list[str | Path], fmt: str | None = None) -> tuple[MergeReport, bytes | None]:
    """Merge saved graphs, stores and endpoints into one. Runs have distinct base IRIs, so
    their clips never collide; a run OUT already holds (by its run IRI) is skipped, so merging
    the same run twice adds nothing (its G_e has blank nodes, which would be copied again).

    Every source is opened before anything is written, so a missing or broken one leaves OUT as
    it was. OUT is a file (written by the caller from the returned bytes), a new store folder
    (built beside it and renamed into place when complete), an existing store (all sources in
    one transaction) or an endpoint URL (written in batches of one request each)."""
    if not sources:
        raise UsageError("merge needs at least one SOURCE")
    out_s = str(out)
    kind = _target_kind(out_s)
    for src in sources:
        if str(src) == out_s:
            raise UsageError(f"{src}: OUT is also a SOURCE; merge into a new target")
    opened: list[Store] = []
    try:
        for src in sources:  # all of them first: nothing is written unless every source opens
            opened.append(load_source(src))
        if kind == "file":
            target: Store = EmbeddedStore(None)
        elif kind == "new-store":
            building = Path(out_s).with_name(f".{Path(out_s).name}.merging-{os.getpid()}")
            target = EmbeddedStore(building, clip_log=False)
        else:
            target = open_store(out_s)
        try:
            skipped = _copy_runs(opened, target, one_transaction=kind == "store")
            info = describe(target)
            data = serialize(target, fmt or _emit_name(Path(out_s))) if kind == "file" else None
            report = MergeReport(out_s, len(sources), info.quads, len(info.runs), info.clips, skipped)
        except BaseException:
            target.close()
            if kind == "new-store":
                shutil.rmtree(building, ignore_errors=True)
            raise
        target.close()
        if kind == "new-store":
            os.replace(building, out_s)
    finally:
        for source in opened:
            source.close()
    return report, data


def _target_kind(out: str) -> str:
    """'url', 'file' (by its RDF suffix), 'store' (an existing folder) or 'new-store' (a new
    name without a suffix); any other name is refused rather than made a folder."""
    if is_url(out):
        return "url"
    path = Path(out)
    suffix = path.suffix.lstrip(".").lower()
    if path.is_dir():
        return "store"
    if suffix in FORMATS:
        return "file"
    if path.exists():
        raise UsageError(f"{out}: exists and is neither a store folder nor an RDF file; pick another OUT")
    if suffix and suffix not in STORE_SUFFIXES:
        raise UsageError(f"{out}: unknown graph file extension .{suffix} (use .trig .nq keeping clip graphs, "
                         ".ttl .nt .jsonld flattening them, or a folder name without one, or ending .store, "
                         "for a store)")
    return "new-store"


# Names a new store folder may end with; any other extension is a file rsk cannot write.
STORE_SUFFIXES = ("store", "oxigraph", "db", "rocksdb")


def _run_bases(store: Store) -> set[str]:
    rows = store.query(f"SELECT DISTINCT ?run WHERE {{ ?run a <{RS}Run> }}").rows
    return {r[0].value for r in rows if isinstance(r[0], ox.NamedNode)}


def _copy_runs(sources: list[Store], target: Store, one_transaction: bool) -> list[str]:
    """Copy each source into target, leaving out the runs target already holds."""
    present = _run_bases(target)
    skipped: list[str] = []
    streams = []
    for source in sources:
        runs = _run_bases(source)
        skip = sorted(runs & present)
        skipped += [r for r in skip if r not in skipped]
        present |= runs
        bases = tuple(r[: -len("run")] for r in skip if r.endswith("run"))
        streams.append(_without(source.quads(), bases) if bases else source.quads())
    if one_transaction and isinstance(target, EmbeddedStore) and target.path is not None:
        target.ox.extend(itertools.chain.from_iterable(streams))  # one transaction: all or nothing
    else:
        for quads in streams:
            _copy(quads, target)
    return skipped


def _without(quads: Iterable[ox.Quad], bases: tuple[str, ...]) -> Iterator[ox.Quad]:
    """The quads not about a run under one of `bases` (its clip graphs, G_e graph, individuals)."""
    for q in quads:
        g, subject = q.graph_name, q.subject
        if isinstance(g, ox.NamedNode) and g.value.startswith(bases):
            continue
        if isinstance(subject, ox.NamedNode) and subject.value.startswith(bases):
            continue
        yield q


def _emit_name(path: Path) -> str:
    suffix = path.suffix.lstrip(".").lower()
    return {"nq": "nquads", "jsonld": "json-ld", "json": "json-ld", "turtle": "ttl"}.get(suffix, suffix)


def _copy(quads: Iterable[ox.Quad], target: Store, batch: int = 20000) -> None:
    if isinstance(target, EmbeddedStore):
        target.ox.extend(quads) if target.path is None else target.ox.bulk_extend(quads)
        return
    default: list[str] = []
    graphs: dict[str, list[str]] = {}
    n = 0
    for q in quads:
        line = f"{q.subject} {q.predicate} {q.object}"
        if isinstance(q.graph_name, ox.DefaultGraph):
            default.append(line)
        else:
            graphs.setdefault(q.graph_name.value, []).append(line)
        n += 1
        if n >= batch:
            target.write(trig_body(default, graphs))
            default, graphs, n = [], {}, 0
    if n:
        target.write(trig_body(default, graphs))


# --- info ----------------------------------------------------------------------------------------


@dataclass
class RunInfo:
    run: str
    clips: int
    start: float | None
    end: float | None
    model: str | None = None


@dataclass
class StoreInfo:
    source: str
    quads: int
    default_graph_triples: int
    named_graphs: int
    clip_graph_triples: int
    ontology_graph_triples: int
    clips: int
    start: float | None
    end: float | None
    entities: int
    events: int
    other_graphs: int = 0
    runs: list[RunInfo] = field(default_factory=list)
    event_types: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)

    def to_text(self) -> str:
        span = "-" if self.start is None else f"{self.start:g} s .. {self.end:g} s"
        lines = [
            f"source      {self.source}",
            f"runs        {len(self.runs)}",
            f"clips       {self.clips}",
            f"time span   {span}",
            f"events      {self.events}",
            f"entities    {self.entities}",
            f"quads       {self.quads}: {self.default_graph_triples} in the default graph, "
            f"{self.clip_graph_triples} in clip graphs, {self.ontology_graph_triples} in "
            f"{self.other_graphs} other named graph{'s' if self.other_graphs != 1 else ''}",
        ]
        for r in self.runs:
            rspan = "-" if r.start is None else f"{r.start:g} s .. {r.end:g} s"
            lines.append(f"run         {r.run}  {r.clips} clips  {rspan}" + (f"  model {r.model}" if r.model else ""))
        for t, n in sorted(self.event_types.items(), key=lambda kv: (-kv[1], kv[0])):
            lines.append(f"event type  {t}  {n}")
        return "\n".join(lines) + "\n"


def _one(store: Store, query: str) -> list:
    return store.query(query).rows


def describe(store: Store, source: str | None = None) -> StoreInfo:
    """Runs, clips, time span, entities and triple counts of a store (a few aggregate queries)."""
    g = lambda rows: int(rows[0][0].value) if rows and rows[0][0] is not None else 0  # noqa: E731
    quads = g(_one(store, "SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }"))
    default = g(_one(store, "SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }"))
    named = g(_one(store, "SELECT (COUNT(DISTINCT ?g) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } }"))
    clip_triples = g(_one(store, f"SELECT (COUNT(*) AS ?n) WHERE {{ ?g a <{RS}Clip> GRAPH ?g {{ ?s ?p ?o }} }}"))
    entities = g(_one(store, f"""SELECT (COUNT(DISTINCT ?x) AS ?n) WHERE {{
        {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; ?role ?x }} }} UNION {{ ?e <{RS}observedIn> ?c ; ?role ?x }}
        VALUES ?role {{ <{RS}hasAgent> <{RS}hasPatient> <{RS}hasSource> <{RS}hasDestination> <{RS}hasInstrument> }} }}"""))
    type_rows = _one(store, f"""SELECT ?t (COUNT(DISTINCT ?e) AS ?n) WHERE {{
        {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }} UNION {{ ?e <{RS}observedIn> ?c ; a ?t }} }} GROUP BY ?t""")
    event_types = {_local(r[0].value): int(r[1].value) for r in type_rows}
    events = g(_one(store, f"""SELECT (COUNT(DISTINCT ?e) AS ?n) WHERE {{
        {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g }} }} UNION {{ ?e <{RS}observedIn> ?c }} }}"""))
    run_rows = _one(store, f"""SELECT ?run (COUNT(?c) AS ?n) (MIN(?s) AS ?a) (MAX(?e) AS ?b) (SAMPLE(?m) AS ?model) WHERE {{
        ?c <{RS}inRun> ?run ; <{RS}startSeconds> ?s ; <{RS}endSeconds> ?e .
        OPTIONAL {{ ?c <http://www.w3.org/ns/prov#wasAttributedTo> ?m }}
    }} GROUP BY ?run ORDER BY ?run""")
    runs = [RunInfo(run.value, int(n.value), _f(a), _f(b), m.value if m is not None else None)
            for run, n, a, b, m in run_rows]
    empty = _one(store, f"SELECT ?run WHERE {{ ?run a <{RS}Run> FILTER NOT EXISTS {{ ?c <{RS}inRun> ?run }} }}")
    runs += [RunInfo(run.value, 0, None, None) for (run,) in empty]
    index = time_index(store)
    ontology_triples = other = 0
    for (og,) in _one(store, f"SELECT DISTINCT ?g WHERE {{ GRAPH ?g {{ ?s ?p ?o }} FILTER NOT EXISTS {{ ?g a <{RS}Clip> }} }}"):
        other += 1
        ontology_triples += g(_one(store, f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH <{og.value}> {{ ?s ?p ?o }} }}"))
    span = index.span
    return StoreInfo(
        source=source or store.location,
        quads=quads,
        default_graph_triples=default,
        named_graphs=named,
        clip_graph_triples=clip_triples,
        ontology_graph_triples=ontology_triples,
        clips=len(index),
        start=span[0] if span else None,
        end=span[1] if span else None,
        entities=entities,
        events=events,
        other_graphs=other,
        runs=runs,
        event_types=event_types,
    )


def _f(term) -> float | None:
    return None if term is None else float(term.value)


def _local(iri: str) -> str:
    if iri.startswith(RS):
        return "rs:" + iri[len(RS):]
    return iri
