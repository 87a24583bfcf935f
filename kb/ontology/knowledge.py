"""The ontology side of a caption: load an ontology, and the knowledge graph G_e of one entity.

    g = entity_graph(RS.CentricMug)      # networkx.MultiDiGraph, edges carry label/kind/quantifier/inferred

G_e (the paper's "labelled directed graph" of an entity, its fig. "From ontology system to object
taxonomy") holds, for the entity and every named superclass up to the root (or `depth` levels up):
its named superclasses (`subClassOf`), its equivalent-class definitions (`equivalentClass` edges to
the named parts of an intersection or union, with `operator`), its restrictions (an edge to the
filler labelled with the property, with `quantifier` some/only/value/self/min/max/exactly and
`cardinality`), its disjoint classes (`disjointWith`, including owl:AllDisjointClasses); for the
entity alone its direct subclasses, classes defined from it (`HotWater ≡ Water ⊓ ...` is an edge
into Water) and, on request, its individuals. With `inferred=True` the superclasses HermiT infers
beyond the told ones come in as edges with `inferred=True`, read from the cached `rsk reason`
report of the same ontology (rsk.kb.ontology.reasoner; HermiT runs only when the file changed).
An action's node carries its signature annotations (rs:agentEdge, ...), so a saved G_e still says
which edges the action yields.

A named part of an equivalent intersection counts as a parent for the recursion (it is a told
superclass, just written as a definition). Anonymous class expressions inside a filler become
nodes of their own (kind "expression") with `intersectionOf` / `unionOf` / `complementOf` edges.
Results are cached per (ontology object, entity, options); the graphs returned are frozen. The
caches assume an ontology graph is not changed after its first use (a change of size is noticed).
"""
from __future__ import annotations

import subprocess
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

from rdflib import OWL, RDF, RDFS, SKOS, BNode, Graph, Literal, URIRef

from rsk.errors import RenderError, UnknownEntityError, UsageError
from rsk.kb.ontology.index import EDGE_ANNOTATIONS, Ontology, load_graph
from rsk.kb.ontology.names import local_name

if TYPE_CHECKING:  # networkx is imported when a G_e graph is asked for, not for its triples
    import networkx as nx

__all__ = ["load_graph", "entity_graph", "entity_rdf", "entity_triples", "entity_dot", "entity_json",
           "entity_text", "render_dot", "resolve_entity", "query", "edge_text", "iter_edges"]

_QUANTIFIERS = [
    (OWL.someValuesFrom, "some", None), (OWL.allValuesFrom, "only", None),
    (OWL.hasValue, "value", None), (OWL.hasSelf, "self", None),
    (OWL.minQualifiedCardinality, "min", OWL.onClass), (OWL.maxQualifiedCardinality, "max", OWL.onClass),
    (OWL.qualifiedCardinality, "exactly", OWL.onClass), (OWL.minCardinality, "min", None),
    (OWL.maxCardinality, "max", None), (OWL.cardinality, "exactly", None),
]
_OPERATORS = {OWL.intersectionOf: "intersection", OWL.unionOf: "union"}
_DECLARATIONS = {OWL.Class, RDFS.Class, OWL.NamedIndividual, OWL.ObjectProperty,
                 OWL.DatatypeProperty, OWL.AnnotationProperty, OWL.Restriction}
_ANNOTATIONS = (RDFS.label, SKOS.prefLabel, SKOS.altLabel,
                *(URIRef(a) for a in EDGE_ANNOTATIONS))


# ---------------------------------------------------------------------------------------------
# G_e


def entity_graph(term: URIRef, ontology: Graph | None = None, depth: int | None = None,
                 inferred: bool = False, individuals: bool = False) -> nx.MultiDiGraph:
    """G_e of `term` as a frozen MultiDiGraph (copy it to change it).

    Nodes: URIRefs (named terms), Literals (hasValue fillers) and BNodes (anonymous expressions),
    with attributes `label`, `kind`. Edges: `label` (property or axiom name), `kind`
    ("subClassOf", "equivalentClass", "restriction", "disjointWith", "type", "intersectionOf",
    "unionOf", "complementOf", "oneOf", "subPropertyOf", "domain", "range", "inverseOf",
    "assertion"), `quantifier`, `cardinality`, `operator`, `via`, `inferred`.
    """
    return _index(ontology).entity(term, depth, inferred, individuals)[0]


def entity_triples(term: URIRef, ontology: Graph | None = None, depth: int | None = None,
                   inferred: bool = False, individuals: bool = False) -> frozenset:
    """G_e as the ontology's own axioms (OWL in RDF), plus declarations and labels of its nodes.

    Blank nodes are the ontology's, so the union of several G_e shares each axiom once (eq. 3).
    Inferred superclasses are added as plain rdfs:subClassOf triples.
    """
    return _index(ontology).triples(term, depth, inferred, individuals)


def entity_rdf(term: URIRef, ontology: Graph | None = None, depth: int | None = None,
               inferred: bool = False, individuals: bool = False) -> Graph:
    """G_e as a new rdflib Graph (see entity_triples)."""
    index = _index(ontology)
    graph = Graph()
    for prefix, namespace in index.graph.namespaces():
        graph.bind(prefix, namespace, override=False)
    for triple in index.entity(term, depth, inferred, individuals)[1]:
        graph.add(triple)
    return graph


def _index(ontology: Graph | None) -> "_Index":
    graph = ontology if ontology is not None else load_graph(None)
    key = id(graph)
    entry = _INDEXES.get(key)
    if entry is not None and entry.size == len(graph):
        return entry
    index = _Index(graph)
    if entry is None:
        weakref.finalize(graph, _INDEXES.pop, key, None)
    _INDEXES[key] = index
    return index


class _Triples:
    """The ontology's triples in plain dicts: the lookups G_e needs, ~10x faster than rdflib's store."""

    def __init__(self, graph: Graph):
        self.sp: dict[tuple, list] = {}
        self.po: dict[tuple, list] = {}
        self.s: dict = {}
        self.p: dict = {}
        self.all = set()
        for s, p, o in graph:
            self.all.add((s, p, o))
            self.sp.setdefault((s, p), []).append(o)
            self.po.setdefault((p, o), []).append(s)
            self.s.setdefault(s, []).append((p, o))
            self.p.setdefault(p, []).append((s, o))
        self.objects_of = {o for _, _, o in self.all}

    def objects(self, s, p):
        return self.sp.get((s, p), ())

    def subjects(self, p, o):
        return self.po.get((p, o), ())

    def value(self, s, p):
        found = self.sp.get((s, p))
        return found[0] if found else None

    def predicate_objects(self, s):
        return self.s.get(s, ())

    def subject_objects(self, p):
        return self.p.get(p, ())

    def __contains__(self, triple) -> bool:
        s, p, o = triple
        if o is None:
            return (s, p) in self.sp
        return triple in self.all

    def mentions(self, term) -> bool:
        return term in self.s or term in self.objects_of


def _items(g, node) -> list:
    """The members of an RDF list."""
    out, seen = [], set()
    while node is not None and node != RDF.nil and node not in seen:
        seen.add(node)
        first = g.value(node, RDF.first)
        if first is not None:
            out.append(first)
        node = g.value(node, RDF.rest)
    return out


class _Index:
    """Per-ontology caches: G_e per entity; the hierarchy is the shared `Ontology` index's."""

    def __init__(self, graph: Graph):
        self.graph = graph
        self.size = len(graph)
        self.fast = _Triples(graph)
        self.onto = Ontology.of(graph)
        self._descriptions: dict[URIRef, tuple] = {}
        self.cache: dict[tuple, tuple[_Sketch, frozenset]] = {}
        self.graphs: dict[tuple, nx.MultiDiGraph] = {}
        self._inferred: dict[URIRef, set[URIRef]] | None = None
        self.all_disjoint: dict[URIRef, list[BNode]] = {}
        for axiom in graph.subjects(RDF.type, OWL.AllDisjointClasses):
            for members in graph.objects(axiom, OWL.members):
                for member in _items(graph, members):
                    self.all_disjoint.setdefault(member, []).append(axiom)

    def entity(self, term, depth, inferred, individuals) -> tuple[nx.MultiDiGraph, frozenset]:
        """G_e as a frozen networkx graph and as triples."""
        key, (sketch, triples) = self._built(term, depth, inferred, individuals)
        graph = self.graphs.get(key)
        if graph is None:
            graph = self.graphs[key] = sketch.graph()
        return graph, triples

    def triples(self, term, depth, inferred, individuals) -> frozenset:
        """G_e's triples alone (what a dynamic graph writes): networkx is not needed for them."""
        return self._built(term, depth, inferred, individuals)[1][1]

    def _built(self, term, depth, inferred, individuals) -> tuple[tuple, tuple["_Sketch", frozenset]]:
        if depth is not None and depth < 1:
            raise UsageError(f"depth must be 1 or more, got {depth}")
        if not isinstance(term, URIRef):
            term = URIRef(str(term))
        key = (term, depth, inferred, individuals)
        hit = self.cache.get(key)
        if hit is None:
            if not self.fast.mentions(term):
                raise UnknownEntityError(f"{term} is not a term of this ontology; check the name or "
                                       "pass the ontology that defines it with --ontology")
            builder = _Builder(self, term, inferred)
            builder.run(depth, individuals)
            hit = (builder.nx, frozenset(builder.triples))
            self.cache[key] = hit
        return key, hit

    def description(self, term: URIRef) -> tuple:
        found = self._descriptions.get(term)
        if found is None:
            found = tuple((term, p, o) for p, o in self.fast.predicate_objects(term)
                          if p in _ANNOTATIONS or (p == RDF.type and o in _DECLARATIONS))
            self._descriptions[term] = found
        return found

    def told_ancestors(self, cls: URIRef) -> frozenset:
        """Named classes a class is told to be under: subClassOf, equivalents, intersection parts."""
        return self.onto.ancestors(cls)

    def inferred_parents(self) -> dict[URIRef, set[URIRef]]:
        """HermiT's inferred direct superclasses beyond the told ones (the cached reasoner's)."""
        if self._inferred is None:
            self._inferred = {URIRef(c): set(map(URIRef, ups)) for c, ups in self.onto.inferred_parents().items()}
        return self._inferred


_INDEXES: dict[int, _Index] = {}


class _Sketch:
    """A G_e's nodes and edges in insertion order, as the builder adds them; `graph()` makes the networkx
    MultiDiGraph of it (the same graph the builder used to make directly), so writing a G_e's triples
    never imports networkx."""

    def __init__(self, **attrs):
        self.attrs = attrs
        self.nodes: dict = {}
        self.edges: dict[tuple, dict] = {}  # (source, target, key) -> attributes
        self.pairs: set[tuple] = set()

    def __contains__(self, node) -> bool:
        return node in self.nodes

    def add_node(self, node, **attrs) -> None:
        self.nodes.setdefault(node, {}).update(attrs)

    def has_edge(self, source, target, key=None) -> bool:
        return (source, target) in self.pairs if key is None else (source, target, key) in self.edges

    def add_edge(self, source, target, key, **attrs) -> None:
        for node in (source, target):
            self.nodes.setdefault(node, {})
        self.pairs.add((source, target))
        self.edges.setdefault((source, target, key), {}).update(attrs)

    def graph(self) -> nx.MultiDiGraph:
        import networkx as nx

        out = nx.MultiDiGraph(**self.attrs)
        out.add_nodes_from(self.nodes.items())
        out.add_edges_from((s, t, k, attrs) for (s, t, k), attrs in self.edges.items())
        return nx.freeze(out)


class _Builder:
    def __init__(self, index: _Index, term: URIRef, inferred: bool):
        self.index = index
        self.g = index.fast
        self.term = term
        self.inferred = inferred
        self.nx = _Sketch(entity=term)
        self.triples: set = set()
        self._expanded: set = set()

    # -- traversal
    def run(self, depth: int | None, individuals: bool) -> None:
        self.node(self.term)
        level, frontier, seen = 0, [self.term], {self.term}
        while frontier and (depth is None or level < depth):
            nxt = []
            for cls in frontier:
                for parent in self.axioms(cls):
                    if parent not in seen:
                        seen.add(parent)
                        nxt.append(parent)
            frontier, level = nxt, level + 1
        self.children(individuals)

    def axioms(self, cls: URIRef) -> list[URIRef]:
        """Add the axioms of one class (or individual, or property); return its named parents."""
        g, parents = self.g, []
        for sup in g.objects(cls, RDFS.subClassOf):
            self.triple((cls, RDFS.subClassOf, sup))
            if isinstance(sup, URIRef):
                self.edge(cls, sup, "subClassOf", "subClassOf")
                parents.append(sup)
            else:
                self.expression_edge(cls, sup, via="subClassOf")
        for eq in [*g.objects(cls, OWL.equivalentClass), *g.subjects(OWL.equivalentClass, cls)]:
            if eq == cls:
                continue
            self.triple((cls, OWL.equivalentClass, eq) if (cls, OWL.equivalentClass, eq) in g
                        else (eq, OWL.equivalentClass, cls))
            if isinstance(eq, URIRef):
                self.edge(cls, eq, "equivalentClass", "equivalentClass")
                parents.append(eq)
            else:
                parents.extend(self.definition(cls, eq))
        for other in [*g.objects(cls, OWL.disjointWith), *g.subjects(OWL.disjointWith, cls)]:
            self.triple((cls, OWL.disjointWith, other) if (cls, OWL.disjointWith, other) in g
                        else (other, OWL.disjointWith, cls))
            self.edge(cls, other, "disjointWith", "disjointWith")
        for axiom in self.index.all_disjoint.get(cls, ()):
            self.cbd(axiom)
            for members in g.objects(axiom, OWL.members):
                for other in _items(g, members):
                    if other != cls:
                        self.edge(cls, other, "disjointWith", "disjointWith")
        for owner, members in g.subject_objects(OWL.disjointUnionOf):
            parts = list(_items(g, members))
            if owner == cls:
                self.triple((owner, OWL.disjointUnionOf, members))
                self.cbd(members)
                for part in parts:
                    self.edge(cls, part, "equivalentClass", "equivalentClass", operator="union")
            elif cls in parts:
                self.triple((owner, OWL.disjointUnionOf, members))
                self.cbd(members)
                for other in parts:
                    if other != cls:
                        self.edge(cls, other, "disjointWith", "disjointWith")
        for kind in (RDFS.subPropertyOf, RDFS.domain, RDFS.range, OWL.inverseOf):
            for obj in g.objects(cls, kind):
                self.triple((cls, kind, obj))
                self.cbd(obj)
                name = local_name(kind)
                self.edge(cls, obj, name, name)
                if kind == RDFS.subPropertyOf and isinstance(obj, URIRef):
                    parents.append(obj)
        if (cls, RDF.type, OWL.NamedIndividual) in g:
            for prop, obj in g.predicate_objects(cls):
                if prop == RDF.type:
                    if obj not in _DECLARATIONS:
                        self.triple((cls, RDF.type, obj))
                        self.edge(cls, obj, "type", "type")
                        if isinstance(obj, URIRef):
                            parents.append(obj)
                        else:
                            self.expand(obj)
                elif (prop, RDF.type, OWL.ObjectProperty) in g:
                    self.triple((cls, prop, obj))
                    self.edge(cls, obj, self.name(prop), "assertion", property=prop)
        if self.inferred:
            told = self.index.told_ancestors(cls)
            for sup in sorted(self.index.inferred_parents().get(cls, ())):
                if sup not in told and not self.nx.has_edge(cls, sup):
                    self.triple((cls, RDFS.subClassOf, sup))
                    self.edge(cls, sup, "subClassOf", "subClassOf", inferred=True)
                if sup not in parents:
                    parents.append(sup)
        return parents

    def children(self, individuals: bool) -> None:
        g, term = self.g, self.term
        for sub in g.subjects(RDFS.subClassOf, term):
            if isinstance(sub, URIRef):
                self.triple((sub, RDFS.subClassOf, term))
                self.edge(sub, term, "subClassOf", "subClassOf")
        # classes defined from the entity: `HotWater ≡ Water ⊓ ...` is a subclass of Water
        for members in g.subjects(RDF.first, term):
            head = members
            while True:
                previous = next(iter(g.subjects(RDF.rest, head)), None)
                if previous is None:
                    break
                head = previous
            for expr in g.subjects(OWL.intersectionOf, head):
                for defined in g.subjects(OWL.equivalentClass, expr):
                    if isinstance(defined, URIRef) and defined != term:
                        self.triple((defined, OWL.equivalentClass, expr))
                        self.cbd(expr)
                        self.edge(defined, term, "equivalentClass", "equivalentClass",
                                  operator="intersection")
        if self.inferred:
            for sub, sups in self.index.inferred_parents().items():
                if term in sups and term not in self.index.told_ancestors(sub) \
                        and not self.nx.has_edge(sub, term):
                    self.triple((sub, RDFS.subClassOf, term))
                    self.edge(sub, term, "subClassOf", "subClassOf", inferred=True)
        if individuals:
            for ind in g.subjects(RDF.type, term):
                if isinstance(ind, URIRef):
                    self.triple((ind, RDF.type, term))
                    self.edge(ind, term, "type", "type")

    def definition(self, cls, expr) -> list[URIRef]:
        """Edges for an anonymous equivalent class; returns the named parts of an intersection."""
        self.cbd(expr)
        for prop, operator in _OPERATORS.items():
            for members in self.g.objects(expr, prop):
                named = []
                for part in _items(self.g, members):
                    if isinstance(part, URIRef):
                        self.edge(cls, part, "equivalentClass", "equivalentClass", operator=operator)
                        named.append(part)
                    else:
                        self.expression_edge(cls, part, via="equivalentClass", operator=operator)
                return named if operator == "intersection" else []
        self.expression_edge(cls, expr, via="equivalentClass")
        return []

    def expression_edge(self, source, expr, via: str, operator: str | None = None) -> None:
        """A restriction becomes one labelled edge; any other expression a node of its own."""
        self.cbd(expr)
        if (expr, RDF.type, OWL.Restriction) in self.g or (expr, OWL.onProperty, None) in self.g:
            prop = self.g.value(expr, OWL.onProperty)
            for pred, quantifier, qualifier in _QUANTIFIERS:
                value = self.g.value(expr, pred)
                if value is None:
                    continue
                cardinality = None
                if quantifier in ("min", "max", "exactly"):
                    cardinality = int(value.toPython()) if isinstance(value, Literal) else None
                    target = self.g.value(expr, qualifier) if qualifier else None
                    target = target if target is not None else OWL.Thing
                elif quantifier == "self":
                    target = source
                else:
                    target = value
                self.node(target)
                self.edge(source, target, self.name(prop), "restriction", quantifier=quantifier,
                          cardinality=cardinality, via=via, operator=operator, property=prop)
                return
        self.node(expr)
        self.edge(source, expr, via, via, operator=operator)

    def expand(self, expr) -> None:
        """Edges inside an anonymous class expression node (fillers like `Hot ⊔ Cold`)."""
        if expr in self._expanded:
            return
        self._expanded.add(expr)
        g = self.g
        for prop, operator in _OPERATORS.items():
            for members in g.objects(expr, prop):
                for part in _items(g, members):
                    name = local_name(prop)
                    if isinstance(part, BNode):
                        self.expression_edge(expr, part, via=name)
                    else:
                        self.edge(expr, part, name, name)
        for part in g.objects(expr, OWL.complementOf):
            if isinstance(part, BNode):
                self.expression_edge(expr, part, via="complementOf")
            else:
                self.edge(expr, part, "complementOf", "complementOf")
        for members in g.objects(expr, OWL.oneOf):
            for part in _items(g, members):
                self.edge(expr, part, "oneOf", "oneOf")

    # -- output
    def name(self, term) -> str:
        if isinstance(term, BNode):
            inverse = self.g.value(term, OWL.inverseOf)
            return f"inverse({self.name(inverse)})" if inverse is not None else _render(self.g, term)
        if isinstance(term, Literal):
            return str(term)
        return local_name(term)

    def node(self, term) -> None:
        if term in self.nx:
            return
        if isinstance(term, URIRef):
            label = self.g.value(term, RDFS.label)
            kinds = set(self.g.objects(term, RDF.type))
            kind = ("individual" if OWL.NamedIndividual in kinds else
                    "property" if kinds & {OWL.ObjectProperty, OWL.DatatypeProperty} else "class")
            self.nx.add_node(term, label=local_name(term), title=str(label) if label else None,
                             kind=kind)
            self.describe(term)
        elif isinstance(term, Literal):
            self.nx.add_node(term, label=str(term), title=None, kind="literal")
        else:
            self.nx.add_node(term, label=_render(self.g, term), title=None, kind="expression")
            self.expand(term)

    def describe(self, term: URIRef) -> None:
        """Declarations and labels of a named term, so a saved G_e reads without the ontology."""
        self.triples.update(self.index.description(term))

    def edge(self, source, target, label: str, kind: str, quantifier: str | None = None,
             cardinality: int | None = None, via: str | None = None, operator: str | None = None,
             property=None, inferred: bool = False) -> None:
        self.node(source)
        self.node(target)
        if isinstance(property, URIRef):
            self.describe(property)
        key = (kind, label, quantifier, cardinality, operator, via)
        if self.nx.has_edge(source, target, key):
            return
        self.nx.add_edge(source, target, key=key, label=label, kind=kind, quantifier=quantifier,
                         cardinality=cardinality, via=via, operator=operator, inferred=inferred)

    def triple(self, triple) -> None:
        self.triples.add(triple)

    def cbd(self, node) -> None:
        """Copy the blank-node structure under `node` (restrictions, lists) into the triples."""
        if not isinstance(node, BNode):
            return
        stack = [node]
        seen = set()
        while stack:
            current = stack.pop()
            if current in seen:
                continue
            seen.add(current)
            for pred, obj in self.g.predicate_objects(current):
                self.triples.add((current, pred, obj))
                if isinstance(obj, BNode):
                    stack.append(obj)
                elif isinstance(obj, URIRef) and pred != RDF.type:
                    self.describe(obj)


def _render(g: Graph, expr) -> str:
    """A short Manchester-like text for an anonymous class expression."""
    if isinstance(expr, URIRef):
        return local_name(expr)
    if isinstance(expr, Literal):
        return str(expr)
    for prop, word in ((OWL.intersectionOf, " and "), (OWL.unionOf, " or ")):
        members = g.value(expr, prop)
        if members is not None:
            return "(" + word.join(_render(g, m) for m in _items(g, members)) + ")"
    part = g.value(expr, OWL.complementOf)
    if part is not None:
        return f"not {_render(g, part)}"
    members = g.value(expr, OWL.oneOf)
    if members is not None:
        return "{" + ", ".join(_render(g, m) for m in _items(g, members)) + "}"
    prop = g.value(expr, OWL.onProperty)
    if prop is not None:
        for pred, quantifier, qualifier in _QUANTIFIERS:
            value = g.value(expr, pred)
            if value is not None:
                target = g.value(expr, qualifier) if qualifier else None
                filler = _render(g, target) if target is not None else (
                    "" if quantifier in ("min", "max", "exactly") else _render(g, value))
                count = f" {value}" if quantifier in ("min", "max", "exactly") else ""
                return f"({_render(g, prop)} {quantifier}{count} {filler})".replace("  ", " ")
    inverse = g.value(expr, OWL.inverseOf)
    if inverse is not None:
        return f"inverse({_render(g, inverse)})"
    return "_:" + str(expr)[:8]


# ---------------------------------------------------------------------------------------------
# pictures


def entity_dot(graph: nx.MultiDiGraph) -> str:
    """Graphviz DOT text of a G_e: the entity highlighted, every edge labelled."""
    ids = {node: f"n{i}" for i, node in enumerate(graph.nodes)}
    entity = graph.graph.get("entity")
    lines = ["digraph G_e {", '  rankdir=BT;', '  node [shape=box, style="rounded,filled", '
             'fillcolor="#eef3fb", fontname="Helvetica"];', '  edge [fontname="Helvetica", fontsize=10];']
    for node, data in graph.nodes(data=True):
        attrs = [f'label="{_dot_escape(data.get("label") or str(node))}"']
        if node == entity:
            attrs.append('fillcolor="#f9d77e"')
        if data.get("kind") == "expression":
            attrs.append('shape=ellipse')
        elif data.get("kind") in ("individual", "literal"):
            attrs.append('shape=note')
        lines.append(f"  {ids[node]} [{', '.join(attrs)}];")
    styles = {"subClassOf": "", "equivalentClass": ', style=bold, color="#2b6cb0"',
              "disjointWith": ', style=dashed, color="#c53030", arrowhead=none',
              "restriction": ', color="#2f855a"'}
    for source, target, data in graph.edges(data=True):
        text = edge_text(data)
        style = styles.get(data["kind"], "")
        if data.get("inferred"):
            style += ', style=dotted'
        lines.append(f'  {ids[source]} -> {ids[target]} [label="{_dot_escape(text)}"{style}];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def edge_text(data: dict) -> str:
    """`hasMaterial some`, `hasPart min 2`, `subClassOf`, `equivalentClass (intersection)`."""
    text = data["label"]
    if data.get("quantifier"):
        text += f" {data['quantifier']}"
        if data.get("cardinality") is not None:
            text += f" {data['cardinality']}"
    if data.get("operator") and data["kind"] != "restriction":
        text += f" ({data['operator']})"
    if data.get("inferred"):
        text += " [inferred]"
    return text


def _dot_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def render_dot(dot: str, fmt: str) -> bytes:
    """Render DOT text to svg or png with Graphviz's `dot` program."""
    try:
        done = subprocess.run(["dot", f"-T{fmt}"], input=dot.encode(), capture_output=True,
                              timeout=60, check=False)
    except FileNotFoundError:
        raise RenderError("Graphviz `dot` not found; install it (apt-get install graphviz) "
                       "or use --emit dot") from None
    except subprocess.TimeoutExpired:
        raise RenderError("Graphviz `dot` ran past 60 s; try a smaller --depth") from None
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip().splitlines()
        raise RenderError(f"Graphviz `dot -T{fmt}` failed: {message[0] if message else 'no message'}")
    return done.stdout


def iter_edges(graph: nx.MultiDiGraph) -> Iterable[tuple]:
    """(source, target, data) sorted for stable text output."""
    entity = graph.graph.get("entity")
    return sorted(graph.edges(data=True),
                  key=lambda e: (e[0] != entity, str(e[0]), e[2]["kind"], e[2]["label"], str(e[1])))


# ---------------------------------------------------------------------------------------------
# `rsk query`: resolve a name, then show its G_e


def resolve_entity(entity: str, ontology: Graph | None = None):
    """A token, label, CURIE, IRI or class name -> its Link; UnknownEntityError when none fits."""
    from rsk.kb.ontology.linking import Linker

    graph = ontology if ontology is not None else load_graph(None)
    linker = Linker.for_graph(graph)
    link = linker.link(entity)
    if link.term is None:
        why = (f"several terms match it equally well (score {link.score:.2f}); name one exactly"
               if link.score >= linker.threshold else
               f"no label or name matches (closest score {link.score:.2f} < threshold "
               f"{linker.threshold}); check the spelling or pass the right --ontology")
        raise UnknownEntityError(f"unknown entity {entity!r}: {why}")
    return link


def _node_id(node) -> str:
    return f"_:{node}" if isinstance(node, BNode) else str(node)


def entity_json(graph: nx.MultiDiGraph, link=None) -> dict:
    """G_e as plain JSON data: nodes, edges (with their attributes) and how the entity was linked."""
    data = {
        "entity": str(graph.graph.get("entity")),
        "nodes": [{"id": _node_id(n), "label": d.get("label"), "kind": d.get("kind")}
                  for n, d in sorted(graph.nodes(data=True), key=lambda x: str(x[0]))],
        "edges": [{"source": _node_id(s), "target": _node_id(t),
                   **{k: d.get(k) for k in ("label", "kind", "quantifier", "cardinality",
                                            "operator", "via", "inferred")}}
                  for s, t, d in iter_edges(graph)],
    }
    if link is not None:
        data["link"] = {"token": link.token, "term": str(link.term) if link.term else None,
                        "score": link.score, "method": link.method}
    return data


def entity_text(graph: nx.MultiDiGraph, link=None) -> str:
    """G_e for people: a header (how the name was linked), then one edge a line."""
    import networkx as nx

    labels = nx.get_node_attributes(graph, "label")
    entity = graph.graph.get("entity")
    lines = []
    if link is not None:
        lines.append(f"{link.token} -> {entity} ({link.method} match, score {link.score:.2f})")
    edges = list(iter_edges(graph))
    width = max((len(labels[s]) for s, _, _ in edges), default=0)
    middle = max((len(edge_text(d)) for _, _, d in edges), default=0)
    for source, target, data in edges:
        lines.append(f"{labels[source]:<{width}}  {edge_text(data):<{middle}}  {labels[target]}")
    if not edges:
        lines.append(f"{labels.get(entity, entity)}: no axioms in this ontology")
    return "\n".join(lines) + "\n"


def query(entity: str, path: str | Path | None = None, depth: int | None = None,
          inferred: bool = False, individuals: bool = False):
    """`rsk query`: load the ontology, link `entity`, return (link, G_e, ontology graph)."""
    graph = load_graph(path)
    link = resolve_entity(entity, graph)
    return link, entity_graph(link.term, graph, depth=depth, inferred=inferred,
                              individuals=individuals), graph
