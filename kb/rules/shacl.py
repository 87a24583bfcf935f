"""SHACL validation of dynamic graphs (and ontologies) against rsk's shapes, offline or per clip.

    report = validate("run.trig")   # ValidationReport(conforms, results); report.text()

Shapes are standard SHACL: core constraints for clips, events and entities (shapes/clip.ttl,
shapes/event.ttl, and `signature_shapes`, the roles each action class needs by the ontology's
restrictions), and SHACL-SPARQL constraints for the commonsense rules over time
(shapes/commonsense.ttl). Each rule is local: it reads one event, its clip, the clip's start state
(rsk.kb.graph.state) and the ontology, so any engine runs it, clip by clip or on the whole graph,
with the same result. Engines: `pyshacl` (the reference) and `turbo` (pyshacl-turbo, a Rust engine
with pySHACL's API); `auto` is turbo when it is installed. The tests check that they agree.

Data is held in an Oxigraph store (rdflib's in-memory store is far too slow for an hour of clips),
flattened into one graph with the ontology mixed in (as pySHACL's `ont_graph`), so
`sh:class rs:Manipulator` sees that a `rs:WAMArm` is one; a run whose clips carry no state (a
graph written before the state existed, or by hand) gets its state derived from its events first.
StreamValidator checks clip by clip.
"""
from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from rdflib import OWL, RDF, RDFS, XSD, BNode, Dataset, Graph, Literal, Namespace, URIRef
from rdflib.term import Node

from rsk.errors import OntologyLoadError, RskError, ShapesError, UsageError
from rsk.kb import resources
from rsk.kb.safe_parse import parse_rdflib
from rsk.kb.graph import state as run_state
from rsk.kb.ontology.index import Ontology
from rsk.kb.ontology.names import local_name as local
from rsk.kb.ontology.terms import RS
from rsk.kb.rdf import to_oxigraph, to_rdflib

SH = Namespace("http://www.w3.org/ns/shacl#")
RSH = Namespace("https://w3id.org/rsk/shapes#")
PROV = Namespace("http://www.w3.org/ns/prov#")

ENGINES = ("auto", "pyshacl", "turbo", "fast")  # "fast": the old name of auto, kept for a release
STATES = ("auto", "derive", "stored")
INFERENCE = ("none", "rdfs", "owlrl")
DYNAMIC_SHAPES = ("clip.ttl", "event.ttl", "commonsense.ttl")
ONTOLOGY_SHAPES = ("ontology.ttl",)
# rdflib parser names, for shapes and ontology files
FORMATS = {".ttl": "turtle", ".trig": "trig", ".nt": "nt", ".owl": "xml", ".rdf": "xml", ".xml": "xml"}


@dataclass(frozen=True)
class Result:
    """One validation result, placed in time where its focus node is a clip or an event."""

    severity: str  # "Violation" | "Warning" | "Info"
    message: str
    focus: str
    shape: str  # the shape's IRI (or its parent node shape's, for an anonymous property shape)
    path: str | None = None
    value: str | None = None
    clip: str | None = None
    clip_index: int | None = None
    start: float | None = None
    end: float | None = None
    entities: tuple[str, ...] = ()
    confidence: float | None = None  # the confidence of the clip the result rests on (rs:confidence)

    @property
    def rule(self) -> str:
        return local(URIRef(self.shape))

    def line(self) -> str:
        """`[Violation] clip 42 (21.0–22.0 s, confidence 0.41): <message>`"""
        if self.clip_index is not None:
            where = f"clip {self.clip_index}"
            parts = [f"{self.start:.1f}–{self.end:.1f} s"] if self.start is not None and self.end is not None else []
            if self.confidence is not None:
                parts.append(f"confidence {self.confidence:.2f}")
            if parts:
                where += f" ({', '.join(parts)})"
        else:
            where = local(URIRef(self.focus)) if not self.focus.startswith("_:") else self.focus
        text = f"[{self.severity}] {where}: {self.message}"
        if self.value is not None and self.value != self.focus:
            shown = local(URIRef(self.value)) if ":" in self.value else self.value
            if shown not in self.message:
                text += f" (value: {shown})"
        return text


@dataclass
class ValidationReport:
    conforms: bool  # no result of severity Violation (warnings and infos do not fail)
    results: list[Result] = field(default_factory=list)
    engine: str = ""

    def text(self) -> str:
        counts = {s: sum(r.severity == s for r in self.results) for s in ("Violation", "Warning", "Info")}
        head = "conforms" if self.conforms else "does not conform"
        summary = ", ".join(f"{n} {s.lower()}{'s' if n != 1 else ''}" for s, n in counts.items() if n)
        lines = [r.line() for r in self.results]
        return "\n".join([*lines, f"{head}" + (f": {summary}" if summary else "")]) + "\n"

    def to_json(self) -> str:
        return json.dumps({"conforms": self.conforms, "engine": self.engine,
                           "results": [asdict(r) | {"rule": r.rule} for r in self.results]}, indent=2)

    def graph(self) -> Graph:
        """The report as a SHACL sh:ValidationReport graph."""
        g = Graph()
        g.bind("sh", SH)
        report = BNode()
        g.add((report, RDF.type, SH.ValidationReport))
        g.add((report, SH.conforms, Literal(self.conforms)))
        for r in self.results:
            node = BNode()
            g.add((report, SH.result, node))
            g.add((node, RDF.type, SH.ValidationResult))
            g.add((node, SH.resultSeverity, SH[r.severity]))
            g.add((node, SH.resultMessage, Literal(r.message)))
            g.add((node, SH.focusNode, BNode(r.focus[2:]) if r.focus.startswith("_:") else URIRef(r.focus)))
            g.add((node, SH.sourceShape, BNode(r.shape[2:]) if r.shape.startswith("_:") else URIRef(r.shape)))
            if r.path and not r.path.startswith("_:"):
                g.add((node, SH.resultPath, URIRef(r.path)))
            if r.confidence is not None:  # how far the clip it rests on can be trusted
                g.add((node, RS.confidence, Literal(r.confidence, datatype=XSD.double)))
        return g


# ---------------------------------------------------------------------------------------- loading


def _parse(graph: Graph, path: Path, fmt: str, error: type[Exception]) -> None:
    try:
        parse_rdflib(graph, path, fmt, error=error)  # bounded, nothing fetched
    except RskError:
        raise
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except Exception as exc:  # rdflib raises many kinds; report the line where it has one
        line = getattr(exc, "lines", None)
        why = getattr(exc, "_why", None) or getattr(exc, "msg", None) or str(exc).splitlines()[0]
        lineno = line + 1 if isinstance(line, int) else getattr(exc, "lineno", None)
        where = f"{path}:{lineno}" if lineno else f"{path}"
        raise error(f"{where}: {why} (fix the file)") from None


def load_shapes(sources: Sequence[str | Path] | None = None, *, kind: str = "dynamic") -> Graph:
    """The shapes graph from files or folders of .ttl files; the bundled shapes of `kind` when None.

    Raises ShapesError (`file:line: why`) on a file that does not parse, holds no shape, or has a
    `sh:select` that is not valid SPARQL.
    """
    if not sources and kind in _BUNDLED_SHAPES:  # parsed once; each caller gets its own copy
        copy = Graph()
        copy += _BUNDLED_SHAPES[kind]
        for prefix, ns in _BUNDLED_SHAPES[kind].namespaces():
            copy.bind(prefix, ns)
        return copy
    shapes = Graph()
    files: list[tuple[Path, str]] = []
    if not sources:
        names = DYNAMIC_SHAPES if kind == "dynamic" else ONTOLOGY_SHAPES
        for res in resources.shapes_resources():
            if res.name in names:
                files.append((Path(str(res)), "turtle"))
    else:
        for src in sources:
            p = Path(src)
            if p.is_dir():
                found = sorted(p.glob("*.ttl"))
                if not found:
                    raise ShapesError(f"{p}: no .ttl shapes files in this folder")
                files.extend((f, "turtle") for f in found)
            else:
                files.append((p, FORMATS.get(p.suffix.lower(), "turtle")))
    for path, fmt in files:
        one = Graph()
        _parse(one, path, fmt, ShapesError)
        if not any(one.subjects(RDF.type, SH.NodeShape)) and not any(one.subjects(RDF.type, SH.PropertyShape)):
            raise ShapesError(f"{path}: no sh:NodeShape or sh:PropertyShape in this file")
        _check_sparql(one, path, skip=set() if sources else set(one.subjects(RDF.type, SH.NodeShape)))
        shapes += one
        for prefix, ns in one.namespaces():
            shapes.bind(prefix, ns, override=False)
    if not sources:
        _BUNDLED_SHAPES[kind] = shapes
        return load_shapes(None, kind=kind)
    return shapes


_BUNDLED_SHAPES: dict[str, Graph] = {}


def _check_sparql(shapes: Graph, path: Path, skip: set[URIRef]) -> None:
    """Parse every sh:select but those of the shapes in `skip` (the bundled ones: a test parses
    them, and rdflib takes a tenth of a second a query). A query parsed once is known by its text
    (rsk's cache, shared with shape_predicates' analysis), and not parsed again."""
    from rdflib.plugins.sparql import prepareQuery

    known = {c for shape in skip for c in shapes.objects(shape, SH.sparql)}
    for constraint, select in shapes.subject_objects(SH.select):
        if constraint in known:
            continue
        text = _query_text(shapes, constraint, select)
        if _analysis(text)[0]:
            continue
        try:
            prepareQuery(text.replace("$this", "?this"))  # only to say why it does not parse
        except Exception as exc:
            shape = next(shapes.subjects(SH.sparql, constraint), constraint)
            raise ShapesError(f"{path}: shape {local(shape)}: sh:select is not valid SPARQL "
                              f"({str(exc).splitlines()[0]})") from None


def _query_text(shapes: Graph, constraint: Node, query: Node) -> str:
    """A constraint's query with its sh:prefixes declared: what rdflib parses, and the cache's key."""
    header = "".join(f"PREFIX {p}: <{ns}>\n" for p, ns in sorted(_prefixes(shapes, constraint).items()))
    return header + str(query)


def _prefixes(shapes: Graph, constraint: Node) -> dict[str, str]:
    out = {}
    for holder in shapes.objects(constraint, SH.prefixes):
        for decl in shapes.objects(holder, SH.declare):
            p, ns = shapes.value(decl, SH.prefix), shapes.value(decl, SH.namespace)
            if p is not None and ns is not None:
                out[str(p)] = str(ns)
    return out


# ---------------------------------------------------------------------- what the shapes can read

# Read without being named: class membership by every engine (sh:class, sh:targetClass, implicit
# class targets), and what rsk reads to place results in time (_Context).
PLACING = frozenset(str(p) for p in (RDF.type, RDFS.subClassOf, RS.clipIndex, RS.startSeconds, RS.endSeconds,
                                     RS.confidence, RS.observedIn, RS.hasAgent, RS.hasPatient, RS.hasSource,
                                     RS.hasDestination, RS.hasInstrument))
# and what `prepare` reads of the data itself to give defined classes their told superclasses (a graph
# may carry its own class axioms, or be an ontology)
SCM_READS = frozenset(str(p) for p in (OWL.equivalentClass, OWL.intersectionOf, OWL.unionOf, RDF.first, RDF.rest))
QUERIES = (SH.select, SH.ask)
ANALYSIS_VERSION = 2  # 2: the entry says whether the query parses at all


def shape_predicates(shapes: Graph) -> frozenset[str] | None:
    """Every predicate that validating with `shapes` can read, or None when that cannot be told.

    A core constraint reads only the predicates its shape names (paths, targets, sh:equals, ...), so
    every IRI of the shapes graph is taken; a SPARQL query (a constraint, a target, a validator)
    reads the predicates of its triple patterns and property paths. None for a closed shape (it
    reads every predicate of its focus nodes), a query with a variable or negated predicate, or one
    rdflib cannot parse (`$PATH` of a constraint component). A triple of any other predicate
    cannot change a result, so `validate` leaves those out of the engines' store (a recorded hour
    carries a word sense per word and an expected next step per clip, which no bundled shape reads).
    Each query's predicates are kept in rsk's cache, keyed by its text (rdflib takes 0.05-0.1 s a query).
    """
    if any(shapes.triples((None, SH.closed, Literal(True)))):
        return None
    found = {str(t) for triple in shapes for t in triple if isinstance(t, URIRef)}
    for constraint, query in ((c, q) for p in QUERIES for c, q in shapes.subject_objects(p)):
        read = _analysis(_query_text(shapes, constraint, query))[1]
        if read is None:
            return None
        found.update(read)
    return frozenset(found)


def _analysis(text: str) -> tuple[bool, frozenset[str] | None]:
    """(the query parses, the predicates it reads or None), from this process's memory, else rsk's
    cache (`shapes/<sha256>.json`, keyed by the text), else rdflib's parser (and then cached)."""
    import hashlib

    from rsk.kb.cachefile import is_iri, read_json, write_atomic
    from rsk.kb.ontology.index import cache_dir

    digest = hashlib.sha256(text.encode()).hexdigest()
    hit = _READ.get(digest)
    if hit is not None:
        return hit
    path = cache_dir().parent / "shapes" / f"{digest[:40]}.json"
    data = read_json(path)
    if isinstance(data, dict) and data.get("version") == ANALYSIS_VERSION and data.get("sha256") == digest \
            and isinstance(data.get("parses"), bool):
        read = data.get("predicates")
        if read is None or (isinstance(read, list) and all(is_iri(x) for x in read)):
            _READ[digest] = (data["parses"], None if read is None else frozenset(read))
            return _READ[digest]
    found = _parse_predicates(text)  # none, damaged or forged: analyse it again (and replace it)
    _READ[digest] = found
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"version": ANALYSIS_VERSION, "sha256": digest, "parses": found[0],
                                       "predicates": None if found[1] is None else sorted(found[1])}).encode())
    except OSError:
        pass  # a read-only cache: analysed again next time
    return found


_READ: dict[str, tuple[bool, frozenset[str] | None]] = {}


def _parse_predicates(text: str) -> tuple[bool, frozenset[str] | None]:
    """(whether rdflib parses the query, the predicates of its patterns and paths: None for a variable
    or negated one, or no parse)."""
    from rdflib.paths import NegatedPath, Path as PropertyPath
    from rdflib.plugins.sparql import prepareQuery
    from rdflib.term import Variable

    try:
        algebra = prepareQuery(text.replace("$this", "?this")).algebra
    except Exception:
        return False, None
    found: set[str] = set()

    def path_iris(path) -> bool:
        if isinstance(path, URIRef):
            found.add(str(path))
            return True
        if isinstance(path, NegatedPath) or not isinstance(path, PropertyPath):
            return False
        parts = [getattr(path, a) for a in ("args", "arg", "path") if hasattr(path, a)]
        return all(path_iris(x) for part in parts for x in (part if isinstance(part, list) else [part]))

    def walk(node) -> bool:
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "triples" and isinstance(value, list):
                    for triple in value:
                        if len(triple) == 3 and (isinstance(triple[1], Variable) or not path_iris(triple[1])):
                            return False
                elif not walk(value):
                    return False
        elif isinstance(node, (list, tuple)):
            return all(walk(x) for x in node)
        return True

    return True, (frozenset(found) if walk(algebra) else None)


def prune(work, keep: frozenset[str]) -> int:
    """Remove from a pyoxigraph store (every graph) the triples whose predicate is not in `keep`;
    returns how many predicates went."""
    gone = [row["p"] for row in work.query("SELECT DISTINCT ?p WHERE { ?s ?p ?o }", use_default_graph_as_union=True)
            if row["p"].value not in keep]
    for p in gone:
        if _PLAIN_IRI.fullmatch(p.value):  # one update inside the store
            work.update(f"DELETE WHERE {{ ?s <{p.value}> ?o }} ; DELETE WHERE {{ GRAPH ?g {{ ?s <{p.value}> ?o }} }}")
        else:  # an IRI SPARQL cannot spell (a leniently loaded store): quad by quad
            for quad in list(work.quads_for_pattern(None, p, None, None)):
                work.remove(quad)
    return len(gone)


_PLAIN_IRI = re.compile(r'[^\s<>"{}|\\^`]+')


_BUNDLED: Graph | None = None


def bundled_ontology() -> Graph:
    """The bundled ontology as an rdflib graph, parsed once per process."""
    global _BUNDLED
    if _BUNDLED is None:
        try:
            from rsk.kb.ontology.knowledge import load_graph
        except ImportError:
            load_graph = None
        if load_graph is not None:
            _BUNDLED = load_graph(None)
        else:
            g = Graph()
            with resources.ontology_file() as path:
                _parse(g, path, "xml", OntologyLoadError)
            _BUNDLED = g
    return _BUNDLED


def load_ontology(path: str | Path) -> Graph:
    """An ontology file as an rdflib graph (OntologyLoadError, with the line, when it is broken)."""
    try:
        from rsk.kb.ontology.knowledge import load_graph
    except ImportError:  # pragma: no cover - the ontology module is part of rsk
        g = Graph()
        _parse(g, Path(path), FORMATS.get(Path(path).suffix.lower(), "xml"), OntologyLoadError)
        return g
    return load_graph(Path(path))


def load_source(source: str | Path):
    """A saved graph (.ttl .trig .nq .nt .jsonld .owl), a store folder or an endpoint, as a
    pyoxigraph Store of its own for the engines. A file is parsed by Oxigraph straight into that
    store (bounded as every file rsk reads, GraphLoadError naming the file and line; about a second
    for a recorded hour); a folder or an endpoint is opened by rsk.kb.graph.store.open_store and
    copied across."""
    import pyoxigraph as ox

    from rsk.kb.graph.store import format_of, is_url, open_store
    from rsk.kb.rdf import ox_format
    from rsk.kb.safe_parse import read_graph_file

    if not is_url(source) and Path(source).is_file():  # parsed once, straight into the engines' store
        store = ox.Store()
        read_graph_file(store, Path(source), ox_format(format_of(source)))
        return store
    opened = open_store(source, read_only=True)
    try:
        return _as_store(opened)
    finally:
        opened.close()


def flatten(data: Graph | Dataset) -> Graph:
    """All triples of every named graph and the default graph, as one rdflib graph."""
    if isinstance(data, Graph) and not data.context_aware:
        return data
    out = Graph()
    for prefix, ns in data.namespaces():
        out.bind(prefix, ns)
    out.addN((s, p, o, out) for s, p, o, _ in data.quads((None, None, None, None)))
    return out


ASK_ONTOLOGY = f"""PREFIX owl: <http://www.w3.org/2002/07/owl#> PREFIX rs: <{RS}>
ASK {{ ?o a owl:Ontology . FILTER NOT EXISTS {{ ?c a rs:Clip }} }}"""
SCM_INT = """PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
INSERT { ?c rdfs:subClassOf ?m } WHERE { ?c owl:equivalentClass/owl:intersectionOf/rdf:rest*/rdf:first ?m }"""
SCM_UNI = """PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
INSERT { ?m rdfs:subClassOf ?c } WHERE {
  { ?c owl:unionOf ?list } UNION { ?c owl:equivalentClass/owl:unionOf ?list } ?list rdf:rest*/rdf:first ?m }"""
FLATTEN = "INSERT { ?s ?p ?o } WHERE { GRAPH ?g { ?s ?p ?o } } ; DROP NAMED"


def is_ontology(data) -> bool:
    """A source that declares an owl:Ontology and holds no clip: checked with the ontology shapes."""
    store = _as_store(data)
    return bool(store.query(ASK_ONTOLOGY, use_default_graph_as_union=True))


def _as_store(data):
    """Data as a pyoxigraph Store (rdflib graphs are serialized across; an rsk Store's quads are
    copied across through its `dump`; pyoxigraph stores are used as they are)."""
    import pyoxigraph as ox

    from rsk.kb.graph.store import Store

    if isinstance(data, ox.Store):
        return data
    if isinstance(data, Store):
        store = ox.Store()
        store.bulk_load(data.dump(), ox.RdfFormat.N_QUADS, lenient=True)  # a store's own dump: valid
        return store
    if isinstance(data, Graph):
        store = ox.Store()
        if data.context_aware:
            store.bulk_load(data.serialize(format="nquads", encoding="utf-8"), ox.RdfFormat.N_QUADS)
        else:
            store.bulk_load(data.serialize(format="nt", encoding="utf-8"), ox.RdfFormat.N_TRIPLES)
        return store
    raise UsageError(f"cannot validate a {type(data).__name__}: give an rdflib Graph or Dataset, "
                     "an rsk Store or a pyoxigraph Store")


_BUNDLED_NT: bytes | None = None


def prepare(data, ontology: Graph | None, inplace: bool = False, keep: frozenset[str] | None = None):
    """The store every engine validates: data flattened into one graph, plus the ontology, plus
    each defined class's told superclasses and each union member's class. With `keep` (predicate
    IRIs, see `shape_predicates`), the data's triples of any other predicate are left out first.

    For `C owl:equivalentClass [ owl:intersectionOf (A R ...) ]`, `C rdfs:subClassOf A, R, ...`
    (OWL 2 RL rule scm-int), so `sh:class rs:Container` and the rules' `rdfs:subClassOf*` see that a
    PaperCup (≡ Cup ⊓ ∃hasMaterial.Paper) is a Cup; for `C ≡ A ⊔ B`, `A, B rdfs:subClassOf C`
    (scm-uni), so water is Pourable. A fresh in-memory store, unless `inplace` (a store the caller
    owns and gives up).
    """
    global _BUNDLED_NT
    import pyoxigraph as ox

    source = _as_store(data)
    if inplace:
        work = source
    else:
        work = ox.Store()
        work.bulk_load(source.dump(format=ox.RdfFormat.N_QUADS), ox.RdfFormat.N_QUADS)
    if keep is not None:
        prune(work, keep)
    work.update(FLATTEN)
    if ontology is not None:
        if ontology is _BUNDLED:  # serialized once per process
            if _BUNDLED_NT is None:
                _BUNDLED_NT = ontology.serialize(format="nt", encoding="utf-8")
            text = _BUNDLED_NT
        else:
            text = ontology.serialize(format="nt", encoding="utf-8")
        work.bulk_load(text, ox.RdfFormat.N_TRIPLES)
    work.update(SCM_INT)
    work.update(SCM_UNI)
    return work


def _default_graph(store) -> Graph:
    """A pyoxigraph store's default graph as an rdflib Graph (for pySHACL; small graphs only)."""
    import pyoxigraph as ox

    g = Graph()
    g.parse(data=store.dump(format=ox.RdfFormat.N_TRIPLES, from_graph=ox.DefaultGraph()).decode(), format="nt")
    return g


# ------------------------------------------------------------------------------------- validation


def validate(
    data,
    shapes: Graph | Sequence[str | Path] | None = None,
    inference: str = "none",
    engine: str = "auto",
    ontology: Graph | bool | None = None,
    state: str = "auto",
) -> ValidationReport:
    """Validate a dynamic graph (or an ontology) against SHACL shapes.

    data: a saved graph, a store folder or an endpoint (opened by open_store), an rsk Store, an
        rdflib Graph or Dataset, or a pyoxigraph Store; named graphs are flattened into one graph,
        so a clip's event meets its metadata.
    shapes: a shapes Graph, shapes files/folders, or None for the bundled shapes (the dynamic-graph
        shapes with the ontology's signature shapes, or the ontology shapes when `data` is an
        ontology, see `is_ontology`).
    inference: "none", "rdfs" or "owlrl", applied to data + ontology before validation.
    engine: "pyshacl" (reference), "turbo" (pyshacl-turbo) or "auto" (turbo when installed).
    ontology: mixed into the data graph; None = the bundled ontology (not for an ontology source),
        False = none, or a Graph.
    state: where the clips' start states come from: "auto" derives it for the runs whose clips do
        not all carry one (old or hand-written graphs) and keeps what the others carry; "derive"
        recomputes it for every run from its events (a graph edited or merged from pieces of one
        run); "stored" uses what the graph carries, as a plain SHACL engine would.
    """
    if engine not in ENGINES:
        raise UsageError(f"unknown engine {engine!r} (use one of {', '.join(ENGINES)})")
    if inference not in INFERENCE:
        raise UsageError(f"unknown inference {inference!r} (use one of {', '.join(INFERENCE)})")
    if state not in STATES:
        raise UsageError(f"unknown state {state!r} (use one of {', '.join(STATES)})")
    from rsk.kb.graph.store import Store

    owned = isinstance(data, (Graph, str, Path, Store))  # copied into a pyoxigraph store of its own
    data = load_source(data) if isinstance(data, (str, Path)) else _as_store(data)
    ontology_source = is_ontology(data)
    if ontology is None:
        ont = None if ontology_source else bundled_ontology()
    elif ontology is False:
        ont = None
    else:
        ont = ontology
    if shapes is None or isinstance(shapes, (list, tuple)):
        shapes_graph = load_shapes(shapes or None, kind="ontology" if ontology_source else "dynamic")
        if not shapes and not ontology_source and ont is not None:
            shapes_graph += signature_shapes(Ontology.of(ont))
    else:
        shapes_graph = shapes
    engine = _engine(engine)
    keep = None
    if inference == "none":  # an inference could read any triple
        read = shape_predicates(shapes_graph)
        keep = None if read is None else read | run_state.READ_PREDICATES | PLACING | SCM_READS
    work = prepare(data, ont, inplace=owned, keep=keep)
    if not ontology_source and state != "stored":
        add_state(work, Ontology.of(ont) if ont is not None else None, only_missing=state == "auto")
    if engine == "pyshacl":
        raw = _run_standard(_default_graph(work), shapes_graph, inference, "pyshacl")
    else:
        raw = _run_standard(work, shapes_graph, inference, "turbo")
    results = _place(raw, _Context.around(work, (r["focus"] for r in raw)))
    return ValidationReport(conforms=not any(r.severity == "Violation" for r in results),
                            results=results, engine=engine)


def _engine(engine: str) -> str:
    if engine in ("auto", "fast"):
        return "turbo" if _turbo() is not None else "pyshacl"
    return engine


def _pairs(work):
    """`pairs(predicate)` for rsk.kb.graph.state.read_runs over a pyoxigraph store (all graphs)."""
    import pyoxigraph as ox

    def pairs(predicate: str):
        for q in work.quads_for_pattern(None, ox.NamedNode(predicate), None, None):
            yield q.subject.value, q.object.value

    return pairs


def add_state(work, ontology: Ontology | None = None, only_missing: bool = True) -> set[str]:
    """Write the start state of every clip into a (flattened, prepared) store, for the runs whose
    clips lack it (`only_missing`) or for every run (any stored state of those runs is replaced);
    returns the runs it covered. Clip kinds (grasp, hold, release) follow `ontology`'s hierarchy,
    the bundled one by default."""
    import pyoxigraph as ox

    runs = run_state.read_runs(_pairs(work), events=False)
    if only_missing and all(c.has_state for clips in runs.values() for c in clips):
        return set()  # a graph rsk wrote: every clip carries its state
    runs = run_state.read_runs(_pairs(work))
    kind_of = run_state.kinds_from(ontology) if ontology is not None else None
    text, covered = run_state.derive_state(runs, only_missing=only_missing, kind_of=kind_of)
    if not covered:
        return covered
    if any(c.has_state for run in covered for c in runs[run]):
        clips = " ".join(f"<{c.iri}>" for run in covered for c in runs[run] if c.has_state)
        work.update(f"""DELETE {{ ?c <{RS.startState}> ?s . ?s <{RS.grip}> ?g . ?g ?p ?o }}
            WHERE {{ VALUES ?c {{ {clips} }} ?c <{RS.startState}> ?s .
                     OPTIONAL {{ ?s <{RS.grip}> ?g . ?g ?p ?o }} }}""")
    work.bulk_load(text.encode(), ox.RdfFormat.N_TRIPLES)
    return covered


def signature_shapes(onto: Ontology) -> Graph:
    """Core shapes of what each action needs by the ontology: for a told `A ⊑ ∃role.C` (a role
    property under rs:hasParticipant), the events of class A have a `role` value that is a C.

    One node shape per (action, role), `rsh:<Action><Role>Shape`, targeting class A (so its
    subclasses too). A patient required to be rs:Empty is not checked: an empty move's nothing is
    written as no patient at all.
    """
    g = Graph()
    g.bind("rsh", RSH)
    g.bind("rs", RS)
    roles = set(onto.roles())
    for action in onto.actions():
        for prop, quantifier, filler in onto.restrictions(action, inherited=False):
            if quantifier != "some" or prop not in roles or onto.is_a(filler, RS.Empty):
                continue
            name, role = local(action), local(prop)
            shape = RSH[f"{name}{role[:1].upper()}{role[1:]}Shape"]
            constraint = BNode()
            g.add((shape, RDF.type, SH.NodeShape))
            g.add((shape, RDFS.label, Literal(f"{name} {role}")))
            g.add((shape, SH.targetClass, action))
            g.add((shape, SH.property, constraint))
            g.add((constraint, SH.path, prop))
            g.add((constraint, SH.minCount, Literal(1)))
            if filler != OWL.Thing:
                g.add((constraint, SH["class"], filler))
            g.add((constraint, SH.severity, SH.Violation))
            g.add((constraint, SH.message, Literal(
                f"every {name} needs a {role} that is a {local(filler)} "
                f"(the ontology: {name} ⊑ ∃{role}.{local(filler)})")))
    return g


def _turbo():
    try:
        import pyshacl_turbo
    except ImportError:
        return None
    return pyshacl_turbo


def _run_standard(graph, shapes: Graph, inference: str, engine: str) -> list[dict]:
    if engine == "turbo":
        mod = _turbo()
        if mod is None:
            raise UsageError("engine 'turbo' needs pyshacl-turbo (pip install pyshacl-turbo), "
                             "or use --engine pyshacl")
        run = mod.validate
    else:
        import pyshacl

        run = pyshacl.validate
    _, report, text = run(graph, shacl_graph=shapes,
                          inference=None if inference == "none" else inference,
                          allow_warnings=True, allow_infos=True, advanced=False)
    if not isinstance(report, Graph):
        raise ShapesError(f"{engine} rejected the shapes: {' '.join(str(text).split())[:300]}")
    return _read_report(report, shapes)


def _read_report(report: Graph, shapes: Graph) -> list[dict]:
    out = []
    for node in report.objects(None, SH.result):
        shape = report.value(node, SH.sourceShape)
        if isinstance(shape, BNode):  # an anonymous property shape: name its node shape
            parent = next(shapes.subjects(SH.property, shape), None)
            shape = parent if parent is not None else shape
        messages = sorted(str(m) for m in report.objects(node, SH.resultMessage))
        out.append({
            "severity": local(report.value(node, SH.resultSeverity)) or "Violation",
            "message": messages[0] if messages else f"{local(report.value(node, SH.sourceConstraintComponent))} failed",
            "focus": report.value(node, SH.focusNode),
            "shape": shape,
            "path": report.value(node, SH.resultPath),
            "value": report.value(node, SH.value),
            "entities": (),
        })
    return out


TBOX = """PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
CONSTRUCT { ?s ?p ?o } WHERE {
  { ?s ?p ?o . VALUES ?p { rdfs:subClassOf owl:onProperty owl:someValuesFrom } }
  UNION { ?s a owl:Class . BIND (rdf:type AS ?p) BIND (owl:Class AS ?o) } }"""
def _tbox(work) -> Graph:
    """The class axioms the rules read (taxonomy, restrictions), as a small rdflib graph."""
    import pyoxigraph as ox

    g = Graph()
    g.parse(data=work.query(TBOX).serialize(format=ox.RdfFormat.N_TRIPLES).decode(), format="nt")
    return g


ROLE_PROPERTIES = (RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination)


@dataclass
class _Context:
    """Where results sit in time: clip of each event, index and seconds of each clip."""

    # clip -> (index, start seconds, end seconds, confidence)
    clips: dict[Node, tuple[int | None, float | None, float | None, float | None]] = field(default_factory=dict)
    clip_of: dict[Node, Node] = field(default_factory=dict)
    roles: dict[Node, list[Node]] = field(default_factory=dict)
    first_clip: dict[Node, Node] = field(default_factory=dict)

    @classmethod
    def around(cls, work, foci: Iterable[Node]) -> "_Context":
        """What placing these focus nodes in time needs, looked up in the store (a report has a
        few results; a graph has thousands of clips)."""
        import pyoxigraph as ox

        default = ox.DefaultGraph()

        def objects(subject, predicate) -> list:
            return [to_rdflib(q.object) for q in work.quads_for_pattern(
                to_oxigraph(subject), ox.NamedNode(str(predicate)), None, default)]

        def subjects(predicate, obj) -> list:
            return [to_rdflib(q.subject) for q in work.quads_for_pattern(
                None, ox.NamedNode(str(predicate)), to_oxigraph(obj), default)]

        ctx = cls()

        def clip(c) -> None:
            if c not in ctx.clips:
                found = [objects(c, p) for p in (RS.clipIndex, RS.startSeconds, RS.endSeconds, RS.confidence)]
                ctx.clips[c] = tuple(_num(v[0] if v else None, kind)
                                     for v, kind in zip(found, (int, float, float, float)))

        roles = (*ROLE_PROPERTIES, RS.hasInstrument)
        for focus in set(foci):
            if not isinstance(focus, (URIRef, BNode)):
                continue
            if objects(focus, RS.clipIndex) or objects(focus, RS.startSeconds):
                clip(focus)
            observed = objects(focus, RS.observedIn)
            if observed:
                ctx.clip_of[focus] = observed[0]
                clip(observed[0])
                ctx.roles[focus] = [x for p in roles for x in objects(focus, p)]
                continue
            seen_in = [c for p in roles for e in subjects(p, focus) for c in objects(e, RS.observedIn)]
            for c in seen_in:
                clip(c)
            if seen_in:
                ctx.first_clip[focus] = min(seen_in, key=lambda c: ctx.index(c) or 0)
        return ctx

    def index(self, clip: Node) -> int | None:
        return self.clips.get(clip, (None,) * 4)[0]


def _num(term, kind):
    if term is None:
        return None
    try:
        return kind(term)
    except (TypeError, ValueError):
        return None



def _place(raw: list[dict], ctx: _Context) -> list[Result]:
    """Results with their clip, time and entities, sorted by time."""
    out = []
    for r in raw:
        focus = r["focus"]
        if focus in ctx.clips:
            clip = focus
        else:
            clip = ctx.clip_of.get(focus) or ctx.first_clip.get(focus)
        names = tuple(dict.fromkeys(local(x) for x in ctx.roles.get(focus, ())))
        # the entities a result is about: those of the event its message names (all, if it names none)
        named = tuple(n for n in names if re.search(rf"(?<![\w]){re.escape(n)}(?![\w])", r["message"]))
        entities = r["entities"] or named or names
        index, start, end, confidence = ctx.clips.get(clip, (None,) * 4) if clip is not None else (None,) * 4
        out.append(Result(
            severity=r["severity"], message=r["message"], focus=_n3(focus), shape=_n3(r["shape"]),
            path=_n3(r["path"]) if r["path"] is not None else None,
            value=str(r["value"]) if r["value"] is not None else None,
            clip=str(clip) if clip is not None else None,
            clip_index=index, start=start, end=end, entities=tuple(entities), confidence=confidence,
        ))
    order = {"Violation": 0, "Warning": 1, "Info": 2}
    out.sort(key=lambda r: (r.clip_index is None, r.clip_index or 0, order.get(r.severity, 3), r.rule, r.message))
    return out


def _n3(node: Node | None) -> str:
    if node is None:
        return ""
    return f"_:{node}" if isinstance(node, BNode) else str(node)


# -------------------------------------------------------------------------------------- streaming


_RUN_TYPED = re.compile(r"<([^>]+)> (?:a|<http://www\.w3\.org/1999/02/22-rdf-syntax-ns#type>) "
                        + re.escape(f"<{RS.Run}>"))
_IN_RUN = re.compile(re.escape(f"<{RS.inRun}>") + r" <([^>]+)>")
_ROLES = (RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination, RS.hasInstrument)


@dataclass
class _ClipFacts:
    """What the streaming check needs to know of a clip besides its text."""

    events: dict[Node, tuple[set, list]] = field(default_factory=dict)  # event -> (types, [(role, filler)])
    classes: set = field(default_factory=set)  # every class an individual of the clip is typed with
    run: str = ""
    has_state: bool = False

    @classmethod
    def of(cls, graph: Graph, clip: URIRef) -> "_ClipFacts":
        facts = cls(classes=set(graph.objects(None, RDF.type)))
        for event in graph.subjects(RS.observedIn, clip):
            roles = [(p, x) for p, x in graph.predicate_objects(event) if p in _ROLES]
            facts.events[event] = (set(graph.objects(event, RDF.type)), roles)
        return facts


def _nt(graph: Graph) -> str:
    return "".join(f"{s.n3()} {p.n3()} {o.n3()} .\n" for s, p, o in graph)


class StreamValidator:
    """The same shapes as `validate`, clip by clip, with the clip's start state.

        sv = StreamValidator()
        dg.on_clip.append(lambda w: report(sv.check_write(w)))   # a DynamicGraph's hook
        results = sv.check_clip(clip, k, start, end, RS.Pouring,
                                {RS.hasAgent: (wam, RS.WAMArm), RS.hasSource: (cup, RS.GlassCup), ...})

    Each clip is validated by a SHACL engine (pyshacl-turbo, or pySHACL without it) on its own
    triples: its named graph, its metadata with its start state, the run's rdf:type, and the
    ontology's class axioms reachable from the classes it names (superclasses, `some`
    restrictions, their fillers, with scm-int and scm-uni stated as in `prepare`). The rules are
    local, so for every rule that reads only the focus event, its clip, the clip's state and these
    class axioms (all of shapes/commonsense.ttl, and rules written the same way) the results are
    those `validate` gives on the whole graph, and a clip costs the same at any point of a stream.

    A clip whose metadata carries no start state (check_clip, or a writer without one) gets it
    from the validator's own per-run state, fed by every clip it checks, in the order given.
    """

    def __init__(self, ontology: Graph | None = None, shapes: Graph | Sequence[str | Path] | None = None):
        ontology = bundled_ontology() if ontology is None else ontology
        # the class axioms alone (taxonomy, restrictions), defined classes' superclasses stated
        self.tbox = _tbox(prepare(ontology, None))
        self.ontology = Ontology.of(ontology)
        shapes_graph = shapes if isinstance(shapes, Graph) else load_shapes(shapes or None)
        if shapes is None:
            shapes_graph = shapes_graph + signature_shapes(self.ontology)
        self.shapes = shapes_graph
        self.rules = _sparql_shapes(shapes_graph)
        self._compiled: dict[bool, object] = {}
        self._runs: set[str] = set()
        self._cones: dict[Node, str] = {}
        self._cone_sets: dict[frozenset, str] = {}
        self._states: dict[str, run_state.RunState] = {}

    def reset(self) -> None:
        """Forget the runs' state (a new stream starts)."""
        self._runs.clear()
        self._states.clear()

    def check_write(self, write, core: bool = True) -> list[Result]:
        """The results of one clip a dynamic graph wrote (its `on_clip` hook hands a ClipWrite:
        `.iri`, `.index`, `.start`, `.end`, `.graph` the clip's named graph, `.metadata` its
        metadata with its start state, `.turtle` both as text). core=False: the rules alone.

            dg.on_clip.append(lambda w: report(sv.check_write(w)))
        """
        text = getattr(write, "turtle", None)
        if text is None:
            text = _nt(write.graph) + _nt(write.metadata)
        facts = _ClipFacts.of(write.graph, write.iri)
        found = _IN_RUN.search(text)
        facts.run = found.group(1) if found else ""
        facts.has_state = f"<{RS.startState}>" in text
        return self._check(write.iri, write.index, write.start, write.end, text, facts, core)

    def check_clip(
        self,
        clip: URIRef,
        index: int,
        start: float,
        end: float,
        action: URIRef | None,
        roles: Mapping[URIRef, tuple[URIRef, URIRef]],
        *,
        event: URIRef | None = None,
        graph: Graph | None = None,
    ) -> list[Result]:
        """The results of one clip given by its parts: its IRI, index (clips in order), start and
        end seconds, the event's action class (None: no event) and role -> (entity, class).
        With `graph` (the clip's named graph plus its metadata) the core shapes run too; without
        it, the commonsense rules alone, on the event these arguments describe."""
        node = event if event is not None else URIRef(f"{clip}/event")
        facts = _ClipFacts.of(graph, clip) if graph is not None else _ClipFacts()
        lines = [_nt(graph)] if graph is not None else []
        if action is not None:
            types, event_roles = facts.events.setdefault(node, (set(), []))
            types.add(action)
            facts.classes.add(action)
            lines.append(f"<{node}> <{RDF.type}> <{action}> .\n<{node}> <{RS.observedIn}> <{clip}> .\n")
            for role, (entity, cls) in roles.items():
                if (role, entity) not in event_roles:
                    event_roles.append((role, entity))
                facts.classes.add(cls)
                lines.append(f"<{node}> <{role}> <{entity}> .\n<{entity}> <{RDF.type}> <{cls}> .\n")
        lines.append(f'<{clip}> <{RS.clipIndex}> "{int(index)}"^^<{XSD.integer}> .\n')
        if graph is not None:
            facts.run = str(graph.value(clip, RS.inRun) or "")
            facts.has_state = (clip, RS.startState, None) in graph
        return self._check(clip, index, start, end, "".join(lines), facts, core=graph is not None)

    def _check(self, clip: URIRef, index: int, start: float, end: float, text: str, facts: _ClipFacts,
               core: bool) -> list[Result]:
        self._runs.update(_RUN_TYPED.findall(text))  # the first clip of a run states it
        parts = [text, *(f"<{run}> <{RDF.type}> <{RS.Run}> .\n" for run in sorted(self._runs))]
        tracker = self._states.get(facts.run)
        if tracker is None:
            tracker = self._states[facts.run] = run_state.RunState(run_state.kinds_from(self.ontology))
        event = run_state.ClipEvent.of({t for types, _ in facts.events.values() for t in types},
                                       [r for _, roles in facts.events.values() for r in roles])
        if facts.has_state:
            tracker.advance(index, event)
        else:
            parts.append(tracker.clip(str(clip), index, event))
        parts.append(self._cone_text(facts.classes))
        raw = self._run("".join(parts), core)
        stated = re.search(re.escape(f"<{clip}> <{RS.confidence}> ") + r'"([^"]+)"', text)
        ctx = _Context(clips={clip: (index, start, end, _num(stated.group(1) if stated else None, float))})
        for node, (_, roles) in facts.events.items():
            ctx.clip_of[node] = clip
            ctx.roles[node] = [x for p, x in roles if p != RS.hasInstrument]
            for _, x in roles:
                ctx.first_clip[x] = clip
        return _place(raw, ctx)

    def _cone_text(self, classes: set) -> str:
        """N-Triples of the class axioms reachable from these classes (cached per set)."""
        key = frozenset(classes)
        hit = self._cone_sets.get(key)
        if hit is None:
            lines: dict[str, None] = {}
            for cls in sorted(key):
                lines.update(dict.fromkeys(self._cone(cls)))
            hit = self._cone_sets[key] = "".join(lines)
        return hit

    def _cone(self, cls: Node) -> tuple[str, ...]:
        """The class axioms of one class: its triples in the TBox, and those of every superclass,
        restriction and filler they lead to, as N-Triples lines (cached per class)."""
        hit = self._cones.get(cls)
        if hit is None:
            out, seen, todo = [], {cls}, [cls]
            while todo:
                node = todo.pop()
                for p, o in self.tbox.predicate_objects(node):
                    out.append(f"{node.n3()} {p.n3()} {o.n3()} .\n")
                    if o not in seen and (isinstance(o, BNode) or p != RDF.type):
                        seen.add(o)
                        todo.append(o)
            hit = self._cones[cls] = tuple(out)
        return hit

    def _run(self, text: str, core: bool) -> list[dict]:
        shapes = self.shapes if core else self.rules
        mod = _turbo()
        if mod is None:
            return _run_standard(Graph().parse(data=text, format="turtle"), shapes, "none", "pyshacl")
        compiled = self._compiled.get(core)
        if compiled is None:
            compiled = self._compiled[core] = mod.compile_shapes(shapes)
        _, report, _ = compiled.validate(mod.Input(text, "turtle", None, {}), allow_warnings=True,
                                         allow_infos=True)
        return _read_report(report, shapes)


def _sparql_shapes(shapes: Graph) -> Graph:
    """The node shapes of a shapes graph that have a sh:sparql constraint, with what they hold."""
    keep = set(shapes.subjects(SH.sparql, None))
    out = Graph()
    for prefix, ns in shapes.namespaces():
        out.bind(prefix, ns)
    todo, seen = list(keep), set(keep)
    while todo:
        node = todo.pop()
        for p, o in shapes.predicate_objects(node):
            out.add((node, p, o))
            if isinstance(o, (BNode, URIRef)) and o not in seen and (isinstance(o, BNode) or p == SH.prefixes):
                seen.add(o)
                todo.append(o)
    return out
