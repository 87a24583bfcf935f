"""Reading, querying, merging and summarising any SOURCE: a saved graph, a store, an endpoint.

    store = open_store("run.trig", read_only=True); result = sparql(store, "SELECT ...", between=(3, 5))

A SOURCE is whatever `rsk.kb.graph.store.open_store` opens: a saved file in any RDF format (ttl,
trig, nq, nt, json-ld, rdf/owl), a store directory (opened read-only, so a running writer is not
disturbed) or an http(s) SPARQL endpoint. Everything here speaks only the Store protocol.
"""
from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

from rsk.errors import QueryError, UsageError
from rsk.kb.graph.store import EMIT_FORMATS, FILE_FORMATS, KEEPS_GRAPHS, QueryResult, Store, is_url, open_store
from rsk.kb.graph.sparql_limits import check_query, check_timeout
from rsk.kb.graph.timeindex import bind_graphs, strip_opaque
from rsk.kb.rdf import PREFIXES, RS_NS, curie, term_value

RS = RS_NS


# --- serialisation -------------------------------------------------------------------------------


def serialize(store: Store, fmt: str) -> bytes:
    """The whole store in `fmt`: trig/nquads keep named graphs; ttl, nt and json-ld merge them
    into one graph (each event keeps its clip through rs:observedIn, each clip its times)."""
    import pyoxigraph as ox

    from rsk.kb.rdf import ox_format

    fmt = {"nq": "nquads", "jsonld": "json-ld", "turtle": "ttl"}.get(fmt, fmt)
    if fmt not in EMIT_FORMATS:
        raise UsageError(f"unknown RDF format {fmt!r} (use {', '.join(EMIT_FORMATS)})")
    data = store.dump()
    if fmt == "nquads":
        return data
    quads = ox.parse(data, ox.RdfFormat.N_QUADS, lenient=True)  # the store's own dump: already valid
    if fmt in KEEPS_GRAPHS:
        items: list = list(quads)
    else:
        seen: set = set()
        items = []
        for q in quads:
            t = q.triple
            if t not in seen:
                seen.add(t)
                items.append(t)
    rdf_format = ox_format("turtle" if fmt == "ttl" else fmt)
    prefixes = PREFIXES if rdf_format in (ox.RdfFormat.TURTLE, ox.RdfFormat.TRIG) else None
    return ox.serialize(items, format=rdf_format, prefixes=prefixes)


# --- sparql --------------------------------------------------------------------------------------

_UPDATE = re.compile(
    r"^\s*(?:(?:PREFIX\s+[\w.-]*:|BASE)\s*)*"
    r"(INSERT|DELETE|LOAD|CLEAR|CREATE|DROP|COPY|MOVE|ADD|WITH)\b",
    re.I,
)


def is_update(query: str) -> bool:
    """Whether the text is a SPARQL update (looked at past PREFIX/BASE, strings and comments)."""
    return bool(_UPDATE.match(strip_opaque(query)))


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
    check_query(query, allow_service=allow_service)  # size, nesting, SERVICE: before any engine
    if is_update(query):
        if not allow_update:
            raise QueryError("this is a SPARQL update; rsk sparql is read-only unless --allow-update")
        if at is not None or between is not None:
            raise UsageError("--at/--between apply to queries, not updates")
        if not store.persistent:
            raise UsageError(
                "an update on a saved file would be lost; load it into a store first "
                "(rsk merge FILE -o STORE_DIR) and update that"
            )
        store.update(query, timeout=timeout)
        return None
    if at is not None or between is not None:
        index = store.index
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


# Names a new store folder may end with; any other extension is a file rsk cannot write.
STORE_SUFFIXES = ("store", "oxigraph", "db", "rocksdb")


def merge(out: str | Path, sources: list[str | Path], fmt: str | None = None) -> tuple[MergeReport, bytes | None]:
    """Merge saved graphs, stores and endpoints into one. Runs have distinct base IRIs, so
    their clips never collide; a run OUT already holds (by its run IRI) is skipped, so merging
    the same run twice adds nothing (its G_e has blank nodes, which would be copied again).

    Every source is opened and read before anything is written, so a missing or broken one
    leaves OUT as it was. OUT is a file (written by the caller from the returned bytes), a new
    store folder (built beside it and renamed into place when complete), an existing store (every
    source in one load) or an endpoint URL (written in batches of one request each)."""
    if not sources:
        raise UsageError("merge needs at least one SOURCE")
    out_s = str(out)
    if fmt is not None and (is_url(out_s) or Path(out_s).suffix.lstrip(".").lower() not in FILE_FORMATS):
        raise UsageError(f"{out_s}: a store, not a file; --emit only says how to write a target file")
    kind = _target_kind(out_s)
    for src in sources:
        if str(src) == out_s:
            raise UsageError(f"{src}: OUT is also a SOURCE; merge into a new target")
    opened: list[Store] = []
    try:
        for src in sources:  # all of them first: nothing is written unless every source opens
            opened.append(open_store(src, read_only=True))
        building = Path(out_s).with_name(f".{Path(out_s).name}.merging-{os.getpid()}")
        if kind == "file":
            target = open_store(None)
        elif kind == "new-store":
            target = open_store(building, durability="transaction")
        else:
            target = open_store(out_s, durability="transaction")
        try:
            data, skipped = _without_present_runs(opened, target)
            if data:
                target.load(data, "nquads")
            info = describe(target)
            out_data = serialize(target, fmt or _emit_name(Path(out_s))) if kind == "file" else None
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
    return report, out_data


def _emit_name(path: Path) -> str:
    suffix = path.suffix.lstrip(".").lower()
    return {"nq": "nquads", "jsonld": "json-ld", "json": "json-ld", "turtle": "ttl"}.get(suffix, suffix)


def _target_kind(out: str) -> str:
    """'url', 'file' (by its RDF suffix), 'store' (an existing folder) or 'new-store' (a new name
    without a suffix, or ending .store); any other name is refused rather than made a folder."""
    if is_url(out):
        return "url"
    path = Path(out)
    suffix = path.suffix.lstrip(".").lower()
    if path.is_dir():
        return "store"
    if suffix in FILE_FORMATS:
        return "file"
    if path.exists():
        raise UsageError(f"{out}: exists and is neither a store folder nor an RDF file; pick another OUT")
    if suffix and suffix not in STORE_SUFFIXES:
        raise UsageError(f"{out}: unknown graph file extension .{suffix} (use .trig .nq keeping clip graphs, "
                         ".ttl .nt .jsonld flattening them, or a folder name without one, or ending .store, "
                         "for a store)")
    return "new-store"


def _runs(store: Store) -> set[str]:
    rows = store.query(f"SELECT DISTINCT ?run WHERE {{ ?run a <{RS}Run> }}").rows
    return {str(r[0]) for r in rows if r[0] is not None and not str(r[0]).startswith("_:")}


def _without_present_runs(sources: list[Store], target: Store) -> tuple[bytes, list[str]]:
    """Every source's quads as N-Quads, less those of the runs target (or an earlier source) holds:
    a run's clip graphs, G_e graph and individuals all lie under its base IRI."""
    import pyoxigraph as ox

    present = _runs(target)
    skipped: list[str] = []
    parts: list[bytes] = []
    for source in sources:
        runs = _runs(source)
        skip = sorted(runs & present)
        skipped += [r for r in skip if r not in skipped]
        present |= runs
        dump = source.dump()
        bases = tuple(r[: -len("run")] for r in skip if r.endswith("run"))
        if bases:
            kept = (q for q in ox.parse(dump, ox.RdfFormat.N_QUADS)
                    if not (isinstance(q.graph_name, ox.NamedNode) and q.graph_name.value.startswith(bases))
                    and not (isinstance(q.subject, ox.NamedNode) and q.subject.value.startswith(bases)))
            dump = ox.serialize(kept, format=ox.RdfFormat.N_QUADS)
        parts.append(dump if dump.endswith(b"\n") or not dump else dump + b"\n")
    return b"".join(parts), skipped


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
    g = lambda rows: int(term_value(rows[0][0])) if rows and rows[0][0] is not None else 0  # noqa: E731
    quads = g(_one(store, "SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }"))
    default = g(_one(store, "SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }"))
    named = g(_one(store, "SELECT (COUNT(DISTINCT ?g) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } }"))
    clip_triples = g(_one(store, f"SELECT (COUNT(*) AS ?n) WHERE {{ ?g a <{RS}Clip> GRAPH ?g {{ ?s ?p ?o }} }}"))
    entities = g(_one(store, f"""SELECT (COUNT(DISTINCT ?x) AS ?n) WHERE {{
        {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; ?role ?x }} }} UNION {{ ?e <{RS}observedIn> ?c ; ?role ?x }}
        VALUES ?role {{ <{RS}hasAgent> <{RS}hasPatient> <{RS}hasSource> <{RS}hasDestination> <{RS}hasInstrument> }} }}"""))
    type_rows = _one(store, f"""SELECT ?t (COUNT(DISTINCT ?e) AS ?n) WHERE {{
        {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }} UNION {{ ?e <{RS}observedIn> ?c ; a ?t }} }} GROUP BY ?t""")
    event_types = {curie(r[0], {"rs": RS}) or str(r[0]): int(term_value(r[1])) for r in type_rows}
    events = g(_one(store, f"""SELECT (COUNT(DISTINCT ?e) AS ?n) WHERE {{
        {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g }} }} UNION {{ ?e <{RS}observedIn> ?c }} }}"""))
    run_rows = _one(store, f"""SELECT ?run (COUNT(?c) AS ?n) (MIN(?s) AS ?a) (MAX(?e) AS ?b) (SAMPLE(?m) AS ?model) WHERE {{
        ?c <{RS}inRun> ?run ; <{RS}startSeconds> ?s ; <{RS}endSeconds> ?e .
        OPTIONAL {{ ?c <http://www.w3.org/ns/prov#wasAttributedTo> ?m }}
    }} GROUP BY ?run ORDER BY ?run""")
    runs = [RunInfo(str(run), int(term_value(n)), _f(a), _f(b), str(m) if m is not None else None)
            for run, n, a, b, m in run_rows]
    empty = _one(store, f"SELECT ?run WHERE {{ ?run a <{RS}Run> FILTER NOT EXISTS {{ ?c <{RS}inRun> ?run }} }}")
    runs += [RunInfo(str(run), 0, None, None) for (run,) in empty]
    index = store.index
    ontology_triples = other = 0
    for (og,) in _one(store, f"SELECT DISTINCT ?g WHERE {{ GRAPH ?g {{ ?s ?p ?o }} FILTER NOT EXISTS {{ ?g a <{RS}Clip> }} }}"):
        other += 1
        ontology_triples += g(_one(store, f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH <{og}> {{ ?s ?p ?o }} }}"))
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
    return None if term is None else float(str(term))
