"""SHACL validation of dynamic graphs (and ontologies) against rsk's shapes, offline or per clip.

    report = validate("run.trig")   # ValidationReport(conforms, results); report.text()

Shapes (shapes/*.ttl) are standard SHACL: core constraints for clips, events and entities, and
SHACL-SPARQL constraints for the commonsense rules over time. Engines behind the same shapes:
`pyshacl` (the reference), `turbo` (pyshacl-turbo, a Rust engine with pySHACL's API) and `fast`
(core shapes through turbo, the recognised commonsense rules in one time-ordered pass, see
rsk.kb.rules.temporal_rules); `auto` is `fast`. The tests check that the engines agree.
Data is held in an Oxigraph store (rdflib's in-memory store is far too slow for an hour of
clips), flattened into one graph with the ontology mixed in (as pySHACL's `ont_graph`), so
`sh:class rs:Manipulator` sees that a `rs:WAMArm` is one. StreamValidator checks clip by clip.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from rdflib import OWL, RDF, RDFS, BNode, Dataset, Graph, Literal, Namespace, URIRef
from rdflib.term import Node

from rsk.errors import OntologyLoadError, ShapesError, UsageError
from rsk.kb import resources
from rsk.kb.rules.temporal_rules import Event, OntologyIndex, RuleState, local, recognised_rules

SH = Namespace("http://www.w3.org/ns/shacl#")
RS = Namespace(resources.ONTOLOGY_NS)
PROV = Namespace("http://www.w3.org/ns/prov#")

ENGINES = ("auto", "pyshacl", "turbo", "fast")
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

    @property
    def rule(self) -> str:
        return local(URIRef(self.shape))

    def line(self) -> str:
        """`[Violation] clip 42 (21.0–22.0 s): <message>`"""
        if self.clip_index is not None:
            where = f"clip {self.clip_index}"
            if self.start is not None and self.end is not None:
                where += f" ({self.start:.1f}–{self.end:.1f} s)"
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
        return g


# ---------------------------------------------------------------------------------------- loading


def _parse(graph: Graph, path: Path, fmt: str, error: type[Exception]) -> None:
    try:
        graph.parse(path, format=fmt)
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
        _check_sparql(one, path, skip=set(recognised_rules(one)))
        shapes += one
        for prefix, ns in one.namespaces():
            shapes.bind(prefix, ns, override=False)
    if not sources:
        _BUNDLED_SHAPES[kind] = shapes
        return load_shapes(None, kind=kind)
    return shapes


_BUNDLED_SHAPES: dict[str, Graph] = {}


def _check_sparql(shapes: Graph, path: Path, skip: set[URIRef]) -> None:
    """Parse every sh:select but those of the recognised rules (known good, and slow to parse)."""
    from rdflib.plugins.sparql import prepareQuery

    known = {c for shape in skip for c in shapes.objects(shape, SH.sparql)}
    for constraint, select in shapes.subject_objects(SH.select):
        if constraint in known:
            continue
        prefixes = _prefixes(shapes, constraint)
        header = "".join(f"PREFIX {p}: <{ns}>\n" for p, ns in prefixes.items())
        try:
            prepareQuery(header + str(select).replace("$this", "?this"))
        except Exception as exc:
            shape = next(shapes.subjects(SH.sparql, constraint), constraint)
            raise ShapesError(f"{path}: shape {local(shape)}: sh:select is not valid SPARQL "
                              f"({str(exc).splitlines()[0]})") from None


def _prefixes(shapes: Graph, constraint: Node) -> dict[str, str]:
    out = {}
    for holder in shapes.objects(constraint, SH.prefixes):
        for decl in shapes.objects(holder, SH.declare):
            p, ns = shapes.value(decl, SH.prefix), shapes.value(decl, SH.namespace)
            if p is not None and ns is not None:
                out[str(p)] = str(ns)
    return out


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
    pyoxigraph Store of its own for the engines (opened through rsk.kb.graph.store.open_store:
    files are parsed by Oxigraph, seconds for a one-hour stream where rdflib takes a minute;
    GraphLoadError names the file and line)."""
    from rsk.kb.graph.store import open_store

    store = open_store(source, read_only=True)
    try:
        return _as_store(store)
    finally:
        store.close()


def flatten(data: Graph | Dataset) -> Graph:
    """All triples of every named graph and the default graph, as one rdflib graph."""
    if isinstance(data, Graph) and not data.context_aware:
        return data
    out = Graph()
    for prefix, ns in data.namespaces():
        out.bind(prefix, ns)
    out.addN((s, p, o, out) for s, p, o, _ in data.quads((None, None, None, None)))
    return out


ASK_ONTOLOGY = """PREFIX owl: <http://www.w3.org/2002/07/owl#> PREFIX rs: <https://w3id.org/rsk/onto#>
ASK { ?o a owl:Ontology . FILTER NOT EXISTS { ?c a rs:Clip } }"""
SCM_INT = """PREFIX owl: <http://www.w3.org/2002/07/owl#>
PREFIX rdf: <http://www.w3.org/1999/02/22-rdf-syntax-ns#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
INSERT { ?c rdfs:subClassOf ?m } WHERE { ?c owl:equivalentClass/owl:intersectionOf/rdf:rest*/rdf:first ?m }"""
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


def prepare(data, ontology: Graph | None, inplace: bool = False):
    """The store every engine validates: data flattened into one graph, plus the ontology, plus
    each defined class's told superclasses.

    For `C owl:equivalentClass [ owl:intersectionOf (A R ...) ]`, `C rdfs:subClassOf A, R, ...`
    (OWL 2 RL rule scm-int), so `sh:class rs:Container` and the rules' `rdfs:subClassOf*` see that a
    PaperCup (≡ Cup ⊓ ∃hasMaterial.Paper) is a Cup. A fresh in-memory store, unless `inplace`
    (a store the caller owns and gives up).
    """
    global _BUNDLED_NT
    import pyoxigraph as ox

    source = _as_store(data)
    if inplace:
        work = source
    else:
        work = ox.Store()
        work.bulk_load(source.dump(format=ox.RdfFormat.N_QUADS), ox.RdfFormat.N_QUADS)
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
    return work


def to_rdflib(store) -> Graph:
    """A store's default graph as an rdflib Graph (for pySHACL; small graphs only)."""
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
) -> ValidationReport:
    """Validate a dynamic graph (or an ontology) against SHACL shapes.

    data: a saved graph, a store folder or an endpoint (opened by open_store), an rsk Store, an
        rdflib Graph or Dataset, or a pyoxigraph
        Store; named graphs are flattened into one graph, so the rules see across clips.
    shapes: a shapes Graph, shapes files/folders, or None for the bundled shapes (the dynamic-graph
        shapes, or the ontology shapes when `data` is an ontology, see `is_ontology`).
    inference: "none", "rdfs" or "owlrl", applied to data + ontology before validation (by the
        standard engine: "fast" hands such a run to turbo).
    engine: "pyshacl" (reference), "turbo" (pyshacl-turbo), "fast" (turbo for the core shapes,
        one time-ordered pass for the recognised commonsense rules) or "auto" (= fast).
    ontology: mixed into the data graph; None = the bundled ontology (not for an ontology source),
        False = none, or a Graph.
    """
    if engine not in ENGINES:
        raise UsageError(f"unknown engine {engine!r} (use one of {', '.join(ENGINES)})")
    if inference not in INFERENCE:
        raise UsageError(f"unknown inference {inference!r} (use one of {', '.join(INFERENCE)})")
    from rsk.kb.graph.store import Store

    owned = isinstance(data, (Graph, str, Path, Store))  # copied into a pyoxigraph store of its own
    data = load_source(data) if isinstance(data, (str, Path)) else _as_store(data)
    ontology_source = is_ontology(data)
    if shapes is None or isinstance(shapes, (list, tuple)):
        shapes_graph = load_shapes(shapes or None, kind="ontology" if ontology_source else "dynamic")
    else:
        shapes_graph = shapes
    if ontology is None:
        ont = None if ontology_source else bundled_ontology()
    elif ontology is False:
        ont = None
    else:
        ont = ontology
    engine = "fast" if engine == "auto" else engine
    if engine == "fast" and inference != "none":
        engine = "turbo" if _turbo() is not None else "pyshacl"
    work = prepare(data, ont, inplace=owned)
    if engine == "pyshacl":
        raw = _run_standard(to_rdflib(work), shapes_graph, inference, "pyshacl")
    elif engine == "turbo":
        raw = _run_standard(work, shapes_graph, inference, "turbo")
    else:
        raw = _run_fast(work, shapes_graph)
    results = _place(raw, _Context.of(work))
    return ValidationReport(conforms=not any(r.severity == "Violation" for r in results),
                            results=results, engine=engine)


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


def _without(shapes: Graph, drop: Iterable[URIRef]) -> Graph:
    """The shapes graph less the given node shapes (and their constraint nodes)."""
    drop = set(drop)
    if not drop:
        return shapes
    out = Graph()
    skip: set[Node] = set(drop)
    for shape in drop:
        skip.update(shapes.objects(shape, SH.sparql))
    out += ((s, p, o) for s, p, o in shapes if s not in skip)
    for prefix, ns in shapes.namespaces():
        out.bind(prefix, ns)
    return out


def _has_shapes(shapes: Graph) -> bool:
    return any(shapes.subjects(RDF.type, SH.NodeShape)) or any(shapes.subjects(RDF.type, SH.PropertyShape))


def _run_fast(work, shapes: Graph) -> list[dict]:
    templates = recognised_rules(shapes)
    rest = _without(shapes, templates)
    results: list[dict] = []
    if _has_shapes(rest):
        data = _projection(work, rest)
        results = (_run_standard(data, rest, "none", "turbo") if _turbo() is not None
                   else _run_standard(to_rdflib(work), rest, "none", "pyshacl"))
    if templates:
        state = RuleState(OntologyIndex(_tbox(work)), templates)
        for event in _events(work):
            for r in state.check(event):
                results.append({"severity": local(r.severity), "message": r.message, "focus": r.focus,
                                "shape": r.shape, "path": None, "value": None, "entities": r.entities})
    return results


def _projection(work, shapes: Graph):
    """The triples core shapes can look at: those whose predicate the shapes graph names, and
    rdf:type / rdfs:subClassOf (targets, sh:class). A SHACL core result depends on no other triple
    unless a shape is sh:closed or runs SPARQL; then the whole store is returned.
    """
    import pyoxigraph as ox

    if (None, SH.closed, Literal(True)) in shapes or any(shapes.subject_objects(SH.select)) \
            or any(shapes.subject_objects(SH.ask)) or any(shapes.subject_objects(SH.target)):
        return work
    named = {str(t) for triple in shapes for t in triple if isinstance(t, URIRef)}
    named |= {str(RDF.type), str(RDFS.subClassOf)}
    values = " ".join(f"<{iri}>" for iri in sorted(named))
    text = work.query(f"CONSTRUCT {{ ?s ?p ?o }} WHERE {{ VALUES ?p {{ {values} }} ?s ?p ?o }}") \
        .serialize(format=ox.RdfFormat.N_TRIPLES)
    projected = ox.Store()
    projected.bulk_load(text, ox.RdfFormat.N_TRIPLES)
    return projected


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


def _term(t, cache: dict = {}) -> Node:  # noqa: B006 - a deliberate per-process cache of terms
    """A pyoxigraph term as an rdflib term."""
    hit = cache.get(t)
    if hit is None:
        import pyoxigraph as ox

        if isinstance(t, ox.NamedNode):
            hit = URIRef(t.value)
        elif isinstance(t, ox.BlankNode):
            hit = BNode(t.value)
        else:
            hit = Literal(t.value, lang=t.language, datatype=None if t.language else URIRef(t.datatype.value))
        if len(cache) < 1_000_000:
            cache[t] = hit
    return hit


def _quads(work, predicate: URIRef):
    """(subject, object) rdflib terms of the default-graph triples with this predicate."""
    import pyoxigraph as ox

    p = ox.NamedNode(str(predicate))
    for q in work.quads_for_pattern(None, p, None, ox.DefaultGraph()):
        yield _term(q.subject), _term(q.object)


ROLE_PROPERTIES = (RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination)


def _events(work) -> list[Event]:
    """Every event (subject of rs:observedIn) with its clip order, types and roles, in clip order.

    Read by predicate from the store's indexes (no SPARQL join), so this is linear in the events.
    """
    clip_index: dict[Node, set] = {}
    for c, k in _quads(work, RS.clipIndex):
        clip_index.setdefault(c, set()).add(k)
    observed: dict[Node, set] = {}
    for e, c in _quads(work, RS.observedIn):
        observed.setdefault(e, set()).update(clip_index.get(c, ()))
    roles: dict[Node, dict[Node, list]] = {}
    members: set[Node] = set()
    for p in ROLE_PROPERTIES:
        for e, x in _quads(work, p):
            if e in observed:
                fillers = roles.setdefault(e, {}).setdefault(p, [])
                if x not in fillers:
                    fillers.append(x)
                members.add(x)
    types: dict[Node, set] = {}
    for s, t in _quads(work, RDF.type):
        if s in observed or s in members:
            types.setdefault(s, set()).add(t)
    events = []
    for e, indices in observed.items():
        r = roles.get(e, {})
        index = None
        if len(indices) == 1:
            try:
                index = int(next(iter(indices)))
            except ValueError:
                index = None
        events.append(Event(
            node=e, index=index, types=frozenset(types.get(e, ())),
            agents=tuple(r.get(RS.hasAgent, ())), patients=tuple(r.get(RS.hasPatient, ())),
            sources=tuple(r.get(RS.hasSource, ())), destinations=tuple(r.get(RS.hasDestination, ())),
            entity_types={x: frozenset(types.get(x, ())) for fillers in r.values() for x in fillers},
        ))
    events.sort(key=lambda ev: (ev.index is None, ev.index if ev.index is not None else 0, str(ev.node)))
    return events


@dataclass
class _Context:
    """Where results sit in time: clip of each event, index and seconds of each clip."""

    clips: dict[Node, tuple[int | None, float | None, float | None]] = field(default_factory=dict)
    clip_of: dict[Node, Node] = field(default_factory=dict)
    roles: dict[Node, list[Node]] = field(default_factory=dict)
    first_clip: dict[Node, Node] = field(default_factory=dict)

    @classmethod
    def of(cls, work) -> "_Context":
        ctx = cls()
        index = {c: _num(k, int) for c, k in _quads(work, RS.clipIndex)}
        start = {c: _num(v, float) for c, v in _quads(work, RS.startSeconds)}
        end = {c: _num(v, float) for c, v in _quads(work, RS.endSeconds)}
        for c in set(index) | set(start) | set(end):
            ctx.clips[c] = (index.get(c), start.get(c), end.get(c))
        for e, c in _quads(work, RS.observedIn):
            ctx.clip_of.setdefault(e, c)
            ctx.clips.setdefault(c, (None, None, None))
        for p in (*ROLE_PROPERTIES, RS.hasInstrument):
            for e, x in _quads(work, p):
                c = ctx.clip_of.get(e)
                if c is None:
                    continue
                ctx.roles.setdefault(e, []).append(x)
                old = ctx.first_clip.get(x)
                if old is None or (ctx.index(c) or 0) < (ctx.index(old) or 0):
                    ctx.first_clip[x] = c
        return ctx

    def index(self, clip: Node) -> int | None:
        return self.clips.get(clip, (None, None, None))[0]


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
        entities = r["entities"] or tuple(dict.fromkeys(local(x) for x in ctx.roles.get(focus, ())))
        index, start, end = ctx.clips.get(clip, (None, None, None)) if clip is not None else (None, None, None)
        out.append(Result(
            severity=r["severity"], message=r["message"], focus=_n3(focus), shape=_n3(r["shape"]),
            path=_n3(r["path"]) if r["path"] is not None else None,
            value=str(r["value"]) if r["value"] is not None else None,
            clip=str(clip) if clip is not None else None,
            clip_index=index, start=start, end=end, entities=tuple(entities),
        ))
    order = {"Violation": 0, "Warning": 1, "Info": 2}
    out.sort(key=lambda r: (r.clip_index is None, r.clip_index or 0, order.get(r.severity, 3), r.rule, r.message))
    return out


def _n3(node: Node | None) -> str:
    if node is None:
        return ""
    return f"_:{node}" if isinstance(node, BNode) else str(node)


# -------------------------------------------------------------------------------------- streaming


class StreamValidator:
    """The commonsense rules (and, given the clip's triples, the core shapes) clip by clip.

        sv = StreamValidator()
        for ...:   # as the dynamic graph adds each clip
            results = sv.check_clip(clip, k, start, end, RS.Pouring,
                                    {RS.hasAgent: (wam, RS.WAMArm), RS.hasSource: (cup, RS.GlassCup), ...})

    check_clip arguments, all of which the dynamic graph has at hand when it adds a clip:
      clip:   the clip IRI (`<base>clip/<k>`); index: k, the clip's rs:clipIndex (clips in order);
      start, end: the clip's rs:startSeconds / rs:endSeconds;
      action: the event's class IRI (rs:Pouring, ...), or None when the caption has no event;
      roles:  role IRI (rs:hasAgent, rs:hasPatient, rs:hasSource, rs:hasDestination, ...) ->
              (entity IRI, entity class IRI);
      event:  the event IRI (default `<clip>/event`);
      graph:  optionally the clip's triples (its named graph plus its default-graph metadata): the
              core shapes (clip.ttl, event.ttl) then run on them, with the classes' taxonomy.
    Per-run state (who holds what since when) makes each clip O(1). Results are those
    `validate(..., engine="pyshacl")` gives on the whole graph, for this clip's event.
    """

    def __init__(self, ontology: Graph | None = None, shapes: Graph | Sequence[str | Path] | None = None):
        # the class axioms alone (taxonomy, restrictions), defined classes' superclasses stated
        self.ontology = _tbox(prepare(bundled_ontology() if ontology is None else ontology, None))
        shapes_graph = shapes if isinstance(shapes, Graph) else load_shapes(shapes or None)
        self.templates = recognised_rules(shapes_graph)
        self.index = OntologyIndex(self.ontology)
        self.state = RuleState(self.index, self.templates)
        self.core = _without(shapes_graph, self.templates)
        self._compiled = None
        self._runs: set[Node] = set()
        self._chains: dict[Node, list[tuple[Node, Node, Node]]] = {}

    def reset(self) -> None:
        """Forget the run's state (a new run starts)."""
        self.state = RuleState(self.index, self.templates)
        self._runs.clear()

    def check_write(self, write, core: bool = True) -> list[Result]:
        """check_clip for what rsk.kb.graph.dynamic_graph hands its `on_clip` hooks (a ClipWrite: `.iri`,
        `.index`, `.start`, `.end`, `.graph` the clip's named graph, `.metadata` its metadata).

            dg.on_clip.append(lambda w: report(sv.check_write(w)))
        """
        graph = write.graph
        event = next(graph.subjects(RS.observedIn, None), None)
        action = graph.value(event, RDF.type) if event is not None else None
        roles = {p: (o, graph.value(o, RDF.type)) for p in (RS.hasAgent, RS.hasPatient, RS.hasSource,
                                                             RS.hasDestination)
                 for o in graph.objects(event, p)} if event is not None else {}
        return self.check_clip(write.iri, write.index, write.start, write.end, action, roles,
                               event=event, graph=graph + write.metadata if core else None)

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
        node = event if event is not None else URIRef(f"{clip}/event")
        out: list[Result] = []
        if graph is not None:
            out.extend(self._core(graph, clip, index, start, end))
        if action is None:
            return out
        get = lambda role: tuple(v[0] for r, v in roles.items() if r == role)  # noqa: E731
        ev = Event(node=node, index=index, types=frozenset([action]),
                   agents=get(RS.hasAgent), patients=get(RS.hasPatient), sources=get(RS.hasSource),
                   destinations=get(RS.hasDestination),
                   entity_types={e: frozenset([c]) for e, c in roles.values()})
        for r in self.state.check(ev):
            out.append(Result(severity=local(r.severity), message=r.message, focus=str(node),
                              shape=str(r.shape), clip=str(clip), clip_index=index, start=start,
                              end=end, entities=r.entities))
        return out

    def _taxonomy(self, cls: Node) -> list[tuple[Node, Node, Node]]:
        """The named superclass chain of a class, as triples (cached per class)."""
        triples = self._chains.get(cls)
        if triples is None:
            triples = []
            for sup in self.index.supers(cls):
                if (sup, RDF.type, OWL.Class) in self.ontology:
                    triples.append((sup, RDF.type, OWL.Class))
                triples += [(sup, RDFS.subClassOf, parent) for parent in self.ontology.objects(sup, RDFS.subClassOf)
                            if not isinstance(parent, BNode)]
            self._chains[cls] = triples
        return triples

    def _core(self, graph: Graph, clip: URIRef, index: int, start: float, end: float) -> list[Result]:
        work = Graph(bind_namespaces="none")
        work += graph
        self._runs.update(graph.subjects(RDF.type, RS.Run))  # the first clip of a run states it
        for run in self._runs:
            work.add((run, RDF.type, RS.Run))
        for cls in set(graph.objects(None, RDF.type)):  # the taxonomy the core shapes' sh:class needs
            for triple in self._taxonomy(cls):
                work.add(triple)
        mod = _turbo()
        if mod is not None:
            if self._compiled is None:
                self._compiled = mod.compile_shapes(self.core)
            _, report, _ = self._compiled.validate(work, allow_warnings=True, allow_infos=True)
            raw = _read_report(report, self.core)
        else:
            raw = _run_standard(work, self.core, "none", "pyshacl")
        ctx = _Context(clips={clip: (index, start, end)})
        for event in graph.subjects(RS.observedIn, None):
            ctx.clip_of[event] = clip
            ctx.roles[event] = [x for p in (RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination)
                                for x in graph.objects(event, p)]
        for x in {x for xs in ctx.roles.values() for x in xs}:
            ctx.first_clip[x] = clip
        return _place(raw, ctx)
