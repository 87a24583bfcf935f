"""Pictures of the dynamic knowledge graph through Graphviz: a scene of merged clips, its DOT, SVG or PNG.

    svg = draw("examples/demo_graph.trig", between=(0.0, 10.0), fmt="svg")   # bytes

A *scene* is what a window of clips asserts, merged: one node per entity (the same `glass_cup`
throughout a run), one node per action class, and one edge per distinct triple, labelled with how
many clips asserted it and over which time span, so a 100-clip window stays readable. Entities are
told apart by kind (manipulator, object, substance) from their rdf:type against the ontology's class
hierarchy, and edges by what the ontology says they are (the binary command edges, the edges an
action yields between its roles, the role properties): one `Ontology` index of the run's
`<base>ontology` graph (G_e, which carries each action's signature) over the bundled ontology.
"""
from __future__ import annotations

import gc
import html
import math
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from rdflib import BNode, Dataset, Graph, Literal, URIRef
from rdflib.graph import DATASET_DEFAULT_GRAPH_ID
from rdflib.namespace import OWL, RDF, RDFS, SKOS

from rsk.errors import GraphLoadError, RenderError, UsageError
from rsk.kb.ontology.index import Ontology
from rsk.kb.ontology.names import local_name
from rsk.kb.rdf import RS_NS

_NS = RS_NS

# Kinds of node, checked in this order against the local names of an entity's classes and their
# ancestors (local names, so a foreign ontology's `Operator` or `Food` is told apart too).
KIND_ROOTS = (
    ("manipulator", ("Manipulator", "Operator")),
    ("action", ("Action", "Event")),
    ("substance", ("Substance", "Food")),
    ("object", ("PhysicalObject", "Container", "PhysicalThing", "Empty")),
)
KINDS = ("manipulator", "object", "substance", "action", "class")

# Shape and colour per node kind, shared with the HTML viewer's legend.
NODE_STYLE = {
    "manipulator": {"shape": "hexagon", "fillcolor": "#f4a261", "color": "#9c5a1f", "style": "filled"},
    "object": {"shape": "box", "fillcolor": "#8ecae6", "color": "#1d6f93", "style": "filled,rounded"},
    "substance": {"shape": "ellipse", "fillcolor": "#95d5b2", "color": "#2d6a4f", "style": "filled"},
    "action": {"shape": "cds", "fillcolor": "#ffd166", "color": "#9a7b0a", "style": "filled"},
    "class": {"shape": "note", "fillcolor": "#f1f1f1", "color": "#8a8a8a", "style": "filled,dashed",
              "fontcolor": "#555555"},
}
# Edge groups: command and pour edges carry the clip's facts; the rest are roles and ontology.
EDGE_STYLE = {
    "command": {"color": "#d62828", "style": "solid", "fontcolor": "#d62828"},
    "pour": {"color": "#1d3557", "style": "solid", "fontcolor": "#1d3557"},
    "role": {"color": "#a8a8a8", "style": "solid", "fontcolor": "#7a7a7a", "arrowhead": "vee", "penwidth": "0.9"},
    "knowledge": {"color": "#2a9d8f", "style": "solid", "fontcolor": "#2a9d8f"},
    "type": {"color": "#9a9a9a", "style": "dotted", "fontcolor": "#7a7a7a", "arrowhead": "empty"},
    "subclass": {"color": "#8a8a8a", "style": "dashed", "fontcolor": "#7a7a7a", "arrowhead": "onormal"},
    "restriction": {"color": "#b07aa1", "style": "dashed", "fontcolor": "#8e5a82", "arrowhead": "vee"},
}
EDGE_LEGEND = (
    ("command", "command edge (grasps, holds, pours, …)"),
    ("pour", "pour edge (pouredFrom, pouredInto)"),
    ("role", "event role (hasAgent, hasPatient, …)"),
    ("knowledge", "knowledge (contains, …)"),
    ("type", "rdf:type"),
    ("subclass", "rdfs:subClassOf (ontology)"),
    ("restriction", "restriction (ontology)"),
)
UNDRAWN_RESTRICTIONS = {"canGrasp", "isGraspableBy"}
FORMATS = ("svg", "png", "dot")
LAYOUTS = ("dot", "sfdp")


@dataclass(frozen=True)
class Vocabulary:
    """What the ontology says the edges of a clip are, by IRI and by local name."""

    roles: frozenset[str]  # role property IRIs (rs:hasAgent, ...)
    command: frozenset[str]  # local names of the binary command edges (grasps, pours, ...)
    pour: frozenset[str]  # local names of the edges actions yield between roles (pouredFrom, ...)

    @classmethod
    def of(cls, onto: Ontology) -> "Vocabulary":
        return cls(frozenset(map(str, onto.roles())), frozenset(map(local_name, onto.command_edges())),
                   frozenset(map(local_name, onto.role_edges())))


@dataclass(frozen=True)
class ClipInfo:
    """One clip's metadata from the default graph."""

    iri: str
    index: int
    start: float
    end: float
    caption: str = ""
    confidence: float | None = None
    attention: str | None = None


@dataclass
class Node:
    id: str
    label: str
    kind: str
    iri: str
    clips: list[int] = field(default_factory=list)  # for actions: the clips that observed one
    t0: float = math.inf
    t1: float = -math.inf


@dataclass
class Edge:
    source: str
    target: str
    predicate: str
    group: str
    clips: list[int] = field(default_factory=list)
    t0: float = math.inf
    t1: float = -math.inf


@dataclass
class Scene:
    """Merged nodes and edges of a window of clips, ready for DOT or the viewer."""

    title: str
    clips: list[ClipInfo]
    nodes: dict[str, Node] = field(default_factory=dict)
    edges: dict[tuple[str, str, str], Edge] = field(default_factory=dict)
    ids: dict[tuple[str, str], str] = field(default_factory=dict)  # (prefix, IRI) -> node id
    taken: set[str] = field(default_factory=set, repr=False)

    def id_for(self, prefix: str, iri: str) -> str:
        """A readable node id (`e_glass_cup`), unique per IRI: two runs' `glass_cup`s merged into
        one graph are different individuals and stay two nodes (`e_glass_cup_2`)."""
        key = (prefix, iri)
        nid = self.ids.get(key)
        if nid is None:
            base = prefix + _safe(local_name(iri))
            nid, n = base, 1
            while nid in self.taken:
                n += 1
                nid = f"{base}_{n}"
            self.ids[key] = nid
            self.taken.add(nid)
        return nid


@dataclass
class ClipFacts:
    """What one clip asserts: its events (action class, role -> filler) and its entity triples."""

    events: list[tuple[str, dict[str, str]]]
    triples: list[tuple[str, str, str]]


# --------------------------------------------------------------------------- loading


class Blank(str):
    """A blank node's label: a str, so that comparing and hashing terms stay at C speed."""


class Lit(str):
    """A literal's lexical form, with its datatype IRI (or language) beside it."""

    datatype: str = ""
    lang: str = ""

    def value(self):
        """The Python value of numbers; the text otherwise."""
        dt = self.datatype
        try:
            if dt.endswith(("#integer", "#int", "#long", "#nonNegativeInteger")):
                return int(self)
            if dt.endswith(("#double", "#float", "#decimal")):
                return float(self)
        except ValueError:
            pass
        return str(self)


def _lit(text: str, datatype: str = "", lang: str = "") -> Lit:
    out = Lit(text)
    out.datatype, out.lang = datatype, lang
    return out


# Plain-str constants: rdflib's URIRef compares and hashes in Python, which dominated a 1,000-clip run.
_TYPE, _LABEL, _ALT = str(RDF.type), str(RDFS.label), str(SKOS.altLabel)
_NAMED_INDIVIDUAL = str(OWL.NamedIndividual)
_OBSERVED_IN, _HAS_AGENT, _HAS_PATIENT = _NS + "observedIn", _NS + "hasAgent", _NS + "hasPatient"
_ACTION = _NS + "Action"
_CLIP = _NS + "Clip"
_CLIP_KEYS = {_NS + k: k for k in ("clipIndex", "startSeconds", "endSeconds", "captionText", "confidence", "attentionFile")}


class Quads:
    """Triples per graph (None = the default graph) in one pass over a store, then plain dicts and
    strings: an IRI is a `str`, a blank node a `Blank`, a literal a `Lit` (rdflib's per-context
    lookups cost about a millisecond each, and a run has a graph per clip).
    `store` keeps the source for SPARQL; `dataset` an rdflib input."""

    def __init__(self, store=None, dataset: Dataset | Graph | None = None):
        self.graphs: dict[str | None, list[tuple]] = {}
        self.store = store
        self.dataset = dataset
        self._ontology: Ontology | None = None

    def ontology(self) -> Ontology:
        """The run's own ontology graphs (G_e) over the bundled ontology, as one index."""
        if self._ontology is None:
            parts = [Ontology.of(self.graph(name)) for name in self.graphs if self.is_ontology(name)]
            parts.append(Ontology.load())
            self._ontology = parts[0] if len(parts) == 1 else Ontology.merged(parts)
        return self._ontology

    @classmethod
    def from_store(cls, store) -> "Quads":
        """Every quad of an rsk Store, read from its N-Quads `dump` (parsed by Oxigraph)."""
        import pyoxigraph as ox

        out = cls(store=store)
        named, literal = ox.NamedNode, ox.Literal
        literals: dict = {}
        graphs = out.graphs
        # Inlined term conversion: this loop is most of the time `rsk draw` spends on a long run;
        # the collector is paused while it builds many small tuples (a third of the time at 300k quads).
        paused = gc.isenabled()
        gc.disable()
        try:
            out._read_quads(store, graphs, named, literal, literals, ox)
        finally:
            if paused:
                gc.enable()
        return out

    @staticmethod
    def _read_quads(store, graphs, named, literal, literals, ox) -> None:
        bucket, last_graph = None, object()
        for q in ox.parse(store.dump(), ox.RdfFormat.N_QUADS, lenient=True):  # a store's own dump: valid
            g = q.graph_name
            if g != last_graph:
                last_graph = g
                name = g.value if type(g) is named else None if isinstance(g, ox.DefaultGraph) else Blank(g.value)
                bucket = graphs.get(name)
                if bucket is None:
                    bucket = graphs[name] = []
            sub, obj = q.subject, q.object
            sub = sub.value if type(sub) is named else Blank(sub.value)
            if type(obj) is named:
                obj = obj.value
            elif type(obj) is literal:
                got = literals.get(obj)
                if got is None:
                    got = literals[obj] = _lit(obj.value, "" if obj.language else obj.datatype.value, obj.language or "")
                obj = got
            else:
                obj = Blank(obj.value)
            bucket.append((sub, q.predicate.value, obj))

    @classmethod
    def from_rdflib(cls, data: Dataset | Graph) -> "Quads":
        out = cls(dataset=data)
        if isinstance(data, Dataset):
            graphs = list(data.graphs())
        elif hasattr(data, "contexts"):
            graphs = list(data.contexts())
        else:
            graphs = [data]

        def term(t):
            if isinstance(t, Literal):
                return _lit(str(t), str(t.datatype or ""), t.language or "")
            if isinstance(t, BNode):
                return Blank(t)
            return str(t)

        for g in graphs:
            name = None if g.identifier == DATASET_DEFAULT_GRAPH_ID or g is data else str(g.identifier)
            out.graphs.setdefault(name, []).extend((term(a), str(b), term(c)) for a, b, c in g)
        return out

    def all(self) -> Iterator[tuple]:
        for triples in self.graphs.values():
            yield from triples

    def is_ontology(self, name) -> bool:
        return name is not None and str(name).endswith("ontology")

    def graph(self, name) -> Graph:
        """One graph as rdflib (for the small ontology graph, read with rdflib's list helpers)."""
        def term(t):
            if isinstance(t, Lit):
                return Literal(str(t), lang=t.lang or None, datatype=URIRef(t.datatype) if t.datatype else None)
            return BNode(t) if isinstance(t, Blank) else URIRef(t)

        g = Graph()
        for a, b, c in self.graphs.get(name, ()):
            g.add((term(a), URIRef(b), term(c)))
        return g


def read_quads(source: "str | Path | Store | Dataset | Graph | Quads") -> Quads:
    """A saved graph, store directory or endpoint (opened by rsk.kb.graph.store.open_store), an
    rsk Store, or rdflib data."""
    if isinstance(source, Quads):
        return source
    if isinstance(source, (Dataset, Graph)):
        return Quads.from_rdflib(source)
    from rsk.kb.graph.store import open_store

    return Quads.from_store(open_store(source, read_only=True))


# --------------------------------------------------------------------------- clips


def read_clips(data: Quads) -> list[ClipInfo]:
    """Every rs:Clip with its time, caption and confidence, in time order."""
    meta: dict[str, dict[str, object]] = {}
    typed: set[str] = set()
    for s, p, o in data.all():
        key = _CLIP_KEYS.get(p)
        if key is not None and isinstance(o, Lit):
            meta.setdefault(s, {})[key] = o.value()
        elif p == _TYPE and o == _CLIP:
            typed.add(s)
    clips = []
    for iri, m in meta.items():
        if "startSeconds" not in m and "clipIndex" not in m:
            continue
        if typed and iri not in typed:  # steps and tasks have times too (rsk episodes)
            continue
        index = _clip_number(iri, "clipIndex", m.get("clipIndex", -1), whole=True)
        start = _clip_number(iri, "startSeconds", m.get("startSeconds", index))
        end = _clip_number(iri, "endSeconds", m.get("endSeconds", start))
        conf = m.get("confidence")
        clips.append(ClipInfo(iri, int(index), start, end, str(m.get("captionText", "")),
                              None if conf is None else _clip_number(iri, "confidence", conf),
                              None if "attentionFile" not in m else str(m["attentionFile"])))
    clips.sort(key=lambda c: (c.start, c.index))
    return clips


def _clip_number(iri: str, key: str, value, whole: bool = False) -> float:
    """A clip's number, checked: a graph from elsewhere may say anything, and a clip index that is no
    whole number or a time that is not finite is one error naming the clip, not a traceback."""
    try:
        number = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number) or (whole and not number.is_integer()):
        kind = "a whole number" if whole else "a finite number"
        raise GraphLoadError(f"{iri}: rs:{key} {str(value)!r} is not {kind}; fix the clip "
                             "(`rsk validate SOURCE --layer clips` lists such faults)")
    return number


def select_clips(clips: list[ClipInfo], at: float | None = None,
                 between: tuple[float, float] | None = None) -> tuple[list[ClipInfo], str]:
    """The clips of a moment or a window, and words for the title; UsageError when none match."""
    if not clips:
        raise GraphLoadError("the graph holds no rs:Clip (is it a dynamic graph written by `rsk caption`?)")
    span = f"{clips[0].start:.2f}–{max(c.end for c in clips):.2f} s"
    if at is not None and between is not None:
        raise UsageError("give --at or --between, not both")
    if at is not None:
        chosen = [c for c in clips if c.start <= at <= c.end]
        if not chosen:
            before = [c for c in clips if c.start <= at]
            if not before:
                raise UsageError(f"no clip at t={at:g} s: the graph spans {span}")
            last = before[-1]
            return [last], f"at t = {at:g} s (no clip then; the latest before, {last.start:.2f}–{last.end:.2f} s)"
        return chosen, f"at t = {at:g} s"
    if between is not None:
        a, b = between
        if b < a:
            raise UsageError(f"--between {a:g} {b:g}: the end comes before the start")
        # Overlap of positive length: a clip that only touches the window's edge stays out.
        chosen = [c for c in clips if (c.end > a and c.start < b) or (a == b and c.start <= a <= c.end)]
        if not chosen:
            raise UsageError(f"no clip between {a:g} and {b:g} s: the graph spans {span}")
        return chosen, f"{a:g}–{b:g} s"
    return clips, span


def _iri(t) -> bool:
    return type(t) is str


def clip_facts(data: Quads, clips: Iterable[ClipInfo]) -> dict[str, ClipFacts]:
    """Per clip, its events and entity triples: from its named graph, or for a flattened graph
    (`--emit ttl`), from the events linked by rs:observedIn and the triples between their fillers."""
    out: dict[str, ClipFacts] = {}
    flat: dict | None = None
    roles = Vocabulary.of(data.ontology()).roles
    for clip in clips:
        triples = data.graphs.get(clip.iri)
        if triples is None:
            if flat is None:
                flat = _flat_index(data)
            triples = _flat_triples(flat, clip.iri, roles)
        out[clip.iri] = _facts(triples, roles)
    return out


def _facts(triples: list[tuple], role_iris: frozenset[str]) -> ClipFacts:
    events = {s for s, p, o in triples if p == _OBSERVED_IN}
    if not events:
        events = {s for s, p, o in triples if p == _HAS_AGENT or p == _HAS_PATIENT}
    action: dict = {}
    roles: dict = {}
    facts = set()
    for s, p, o in triples:
        if not _iri(o):
            continue
        if s in events:
            if p == _TYPE and o != _NAMED_INDIVIDUAL:
                if s not in action or (o.startswith(_NS) and not action[s].startswith(_NS)):
                    action[s] = o  # prefer the rs: action class
            elif p in role_iris:
                roles.setdefault(s, {})[local_name(p)] = o
        elif p != _TYPE and p not in role_iris:  # an edge between the clip's entities
            facts.add((s, local_name(p), o))
    evs = [(action.get(ev, _ACTION), roles.get(ev, {})) for ev in sorted(events)]
    return ClipFacts(evs, sorted(facts))


def _flat_index(data: Quads) -> dict:
    by_subject: dict = {}
    observed: dict = {}
    for t in data.all():
        by_subject.setdefault(t[0], []).append(t)
        if t[1] == _OBSERVED_IN:
            observed.setdefault(t[2], []).append(t[0])
    return {"s": by_subject, "clip": observed}


def _flat_triples(index: dict, clip: str, role_iris: frozenset[str]) -> list[tuple]:
    events = index["clip"].get(clip, [])
    out = []
    fillers = set()
    for ev in events:
        for t in index["s"].get(ev, ()):
            out.append(t)
            if t[1] in role_iris:
                fillers.add(t[2])
    for s in fillers:
        out.extend(t for t in index["s"].get(s, ()) if t[2] in fillers)
    return out


# --------------------------------------------------------------------------- ontology


def kind_of(onto: Ontology, types: Iterable[str]) -> str | None:
    """manipulator, action, substance or object: the first of KIND_ROOTS that one of the classes
    or one of their told ancestors is named after; None when none is."""
    names = set()
    for t in types:
        names.add(local_name(t))
        names.update(local_name(a) for a in onto.ancestors(t))
    for kind, roots in KIND_ROOTS:
        if names & set(roots):
            return kind
    return None


def entity_types(data: Quads) -> tuple[dict[str, set[str]], dict[str, str]]:
    """rdf:type (named classes) and rdfs:label of every individual, across the non-ontology graphs."""
    types: dict[str, set[str]] = {}
    labels: dict[str, str] = {}
    for name, triples in data.graphs.items():
        if data.is_ontology(name):
            continue
        for s, p, o in triples:
            if p == _TYPE:
                if _iri(s) and _iri(o) and o != _NAMED_INDIVIDUAL:
                    types.setdefault(s, set()).add(o)
            elif p == _LABEL or p == _ALT:
                if s not in labels:
                    labels[s] = str(o)
    return types, labels


# --------------------------------------------------------------------------- scenes


def build_scene(data: Quads, clips: list[ClipInfo], title: str, ontology: bool = True,
                facts: dict[str, ClipFacts] | None = None) -> Scene:
    """Merge what the clips assert into one scene; ontology=True adds the entities' classes."""
    facts = clip_facts(data, clips) if facts is None else facts
    onto = data.ontology()
    vocab = Vocabulary.of(onto)
    types, labels = entity_types(data)
    scene = Scene(title=title, clips=clips)
    role_kind: dict[str, str] = {}

    def entity(iri: str) -> str:
        nid = scene.id_for("e_", iri)
        if nid not in scene.nodes:
            kind = kind_of(onto, types.get(iri, ())) or role_kind.get(iri) or "object"
            if kind in ("action", "class"):
                kind = role_kind.get(iri, "object")
            scene.nodes[nid] = Node(nid, labels.get(iri, local_name(iri)), kind, str(iri))
        return nid

    def edge(s: str, t: str, pred: str, group: str, clip: ClipInfo | None) -> None:
        e = scene.edges.setdefault((s, pred, t), Edge(s, t, pred, group))
        if clip is not None:
            if not e.clips or e.clips[-1] != clip.index:
                e.clips.append(clip.index)
            e.t0, e.t1 = min(e.t0, clip.start), max(e.t1, clip.end)

    # Roles tell kinds apart where the ontology is silent (a foreign or missing ontology).
    for f in facts.values():
        for _, roles in f.events:
            for role, filler in roles.items():
                role_kind.setdefault(filler, "manipulator" if role == "hasAgent" else "object")
        for s, p, o in f.triples:
            if p in vocab.pour:
                role_kind[s] = "substance"
            if p in vocab.command:
                role_kind.setdefault(s, "manipulator")

    for clip in clips:
        f = facts.get(clip.iri)
        if f is None:
            continue
        for action, roles in f.events:
            aid = scene.id_for("a_", action)
            node = scene.nodes.get(aid)
            if node is None:
                node = scene.nodes[aid] = Node(aid, local_name(action), "action", str(action))
            if not node.clips or node.clips[-1] != clip.index:
                node.clips.append(clip.index)
            node.t0, node.t1 = min(node.t0, clip.start), max(node.t1, clip.end)
            for role, filler in sorted(roles.items()):
                edge(aid, entity(filler), role, "role", clip)
        for s, p, o in f.triples:
            group = "command" if p in vocab.command else "pour" if p in vocab.pour else "knowledge"
            edge(entity(s), entity(o), p, group, clip)

    if ontology:
        _add_classes(scene, types, onto)
    return scene


def _add_classes(scene: Scene, types: dict[str, set[str]], onto: Ontology) -> None:
    def cls(iri: str) -> str:
        cid = scene.id_for("c_", iri)
        if cid not in scene.nodes:
            scene.nodes[cid] = Node(cid, local_name(iri), "class", str(iri))
        return cid

    todo: list[str] = []
    for node in [n for n in scene.nodes.values() if n.kind not in ("action", "class")]:
        for t in sorted(types.get(node.iri, ())):
            scene.edges.setdefault((node.id, "a", cls(t)), Edge(node.id, cls(t), "a", "type"))
            todo.append(t)
            # Restrictions of the entities' own classes only: those of every ancestor (and the
            # grasp lists between manipulators and objects) would bury the clips' facts.
            for prop, word, filler in onto.restrictions(t, inherited=False):
                prop, filler = local_name(prop), str(filler)
                if word in ("some", "only") and prop not in UNDRAWN_RESTRICTIONS:
                    key = (cls(t), f"{prop} {word}", cls(filler))
                    scene.edges.setdefault(key, Edge(cls(t), cls(filler), f"{prop} {word}", "restriction"))
    done: set[str] = set()
    while todo:
        c = todo.pop()
        if c in done:
            continue
        done.add(c)
        for p in sorted(str(p) for p in onto.parents(c) if p != OWL.Thing):
            scene.edges.setdefault((cls(c), "subClassOf", cls(p)), Edge(cls(c), cls(p), "subClassOf", "subclass"))
            todo.append(p)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name)


def edge_ids(scene: Scene) -> dict[tuple[str, str, str], str]:
    """Edge ids in the DOT and SVG of a scene, by (source, predicate, target)."""
    return {key: f"edge{i}" for i, key in enumerate(scene.edges)}


# --------------------------------------------------------------------------- DOT


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _attrs(**kw) -> str:
    return "[" + ", ".join(f"{k}={_q(str(v))}" for k, v in kw.items() if v is not None) + "]"


def _span(t0: float, t1: float) -> str:
    return f"{t0:.1f} s" if abs(t1 - t0) < 0.05 else f"{t0:.1f}–{t1:.1f} s"


def _edge_label(e: Edge) -> str:
    if not e.clips:
        return e.predicate
    n = len(e.clips)
    return f"{e.predicate} ×{n}\n{_span(e.t0, e.t1)}" if n > 1 else f"{e.predicate}\n{_span(e.t0, e.t1)}"


def scene_dot(scene: Scene, layout: str = "dot", legend: bool = True, counts: bool = True) -> str:
    """The scene as Graphviz DOT text: nodes styled by kind, edges by group, a legend and a title.
    counts=False labels edges and actions by name only (the viewer's one layout for all moments)."""
    if layout not in LAYOUTS:
        raise UsageError(f"--layout {layout}: use one of {', '.join(LAYOUTS)}")
    lines = ["digraph rsk {"]
    graph_attrs = dict(label=scene.title, labelloc="t", fontsize="18", fontname="Helvetica",
                       rankdir="LR", nodesep="0.35", ranksep="0.7", bgcolor="white", pad="0.3")
    if layout == "sfdp":
        graph_attrs.update(overlap="prism", splines="true", K="1.4", sep="+12")
    if not counts:  # the viewer's layout is shrunk into a pane: tighter, with bigger type
        graph_attrs.update(nodesep="0.2", ranksep="0.45", pad="0.1")
    big = 0 if counts else 4
    lines.append(f"  graph {_attrs(**graph_attrs)};")
    lines.append(f'  node [fontname="Helvetica", fontsize="{11 + big}", penwidth="1.2"];')
    lines.append(f'  edge [fontname="Helvetica", fontsize="{9 + big}", arrowsize="0.7"];')
    for node in scene.nodes.values():
        label = node.label
        if node.kind == "action" and counts:
            if node.clips:
                n = len(node.clips)
                label = f"{label}\n{n} clip{'s' if n > 1 else ''} · {_span(node.t0, node.t1)}"
        lines.append(f"  {node.id} {_attrs(label=label, id=node.id, tooltip=node.iri if counts else None, **{'class': 'rsk_' + node.kind}, **NODE_STYLE[node.kind])};")
    for key, eid in edge_ids(scene).items():
        e = scene.edges[key]
        style = dict(EDGE_STYLE[e.group])
        if e.clips and e.group != "role" and counts:
            style["penwidth"] = f"{1.2 + min(3.0, math.log2(len(e.clips))):.2f}"
        label = _edge_label(e) if counts else e.predicate
        lines.append(f"  {e.source} -> {e.target} {_attrs(label=label, id=eid, **{'class': 'rsk_' + e.group}, **style)};")
    if legend:
        lines.extend(_legend_dot({n.kind for n in scene.nodes.values()}, {e.group for e in scene.edges.values()}))
    lines.append("}")
    return "\n".join(lines) + "\n"


_LINE = {"solid": "━━━━━", "dashed": "╍ ╍ ╍ ╍", "dotted": "┄┄┄┄┄┄"}


def _legend_dot(kinds: set[str], groups: set[str]) -> list[str]:
    # The kinds and edge groups the picture uses: node kinds as real nodes (one column: no edges
    # between them), edge styles as one table.
    out = ['  subgraph cluster_legend {', f'    graph {_attrs(label="Legend", fontsize="12", style="rounded", color="#bbbbbb", id="legend")};']
    for kind in (k for k in KINDS if k in kinds):
        out.append(f"    legend_{kind} {_attrs(label=kind, **{'class': 'rsk_legend'}, **NODE_STYLE[kind])};")
    rows = "".join(
        f'<TR><TD ALIGN="LEFT"><FONT COLOR="{EDGE_STYLE[g]["color"]}">{_LINE[EDGE_STYLE[g]["style"]]}</FONT></TD>'
        f'<TD ALIGN="LEFT"><FONT COLOR="{EDGE_STYLE[g]["fontcolor"]}">{html.escape(text)}</FONT></TD></TR>'
        for g, text in EDGE_LEGEND if g in groups)
    if rows:
        out.append(f'    legend_edges [shape="plaintext", class="rsk_legend", fontsize="10", '
                   f'label=<<TABLE BORDER="0" CELLSPACING="1" CELLPADDING="1">{rows}</TABLE>>];')
    out.append("  }")
    return out


def render_dot(dot: str, fmt: str = "svg", layout: str = "dot", timeout: float = 120.0) -> bytes:
    """Run Graphviz on DOT text; RenderError when Graphviz is missing or fails."""
    if fmt not in ("svg", "png", "json", "plain"):
        raise UsageError(f"cannot render {fmt!r}: use svg or png")
    exe = shutil.which(layout)
    if exe is None:
        raise RenderError(f"Graphviz `{layout}` not found: install it (apt-get install graphviz)")
    try:
        proc = subprocess.run([exe, f"-T{fmt}"], input=dot.encode(), capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise RenderError(f"Graphviz `{layout}` ran past {timeout:g} s (draw a shorter window with --between)") from None
    if proc.returncode != 0:
        msg = proc.stderr.decode(errors="replace").strip().splitlines()
        raise RenderError(f"Graphviz `{layout}` failed: {msg[-1] if msg else f'exit {proc.returncode}'}")
    return proc.stdout


def draw(source: "str | Path | Dataset | Graph | Quads", at: float | None = None,
         between: tuple[float, float] | None = None, layout: str = "dot", fmt: str = "svg",
         ontology: bool = True) -> bytes:
    """The dynamic graph at a time or over a window as SVG, PNG or DOT bytes."""
    if fmt not in FORMATS:
        raise UsageError(f"cannot draw as {fmt!r}: use one of {', '.join(FORMATS)} (the output file's suffix)")
    if layout not in LAYOUTS:
        raise UsageError(f"--layout {layout}: use one of {', '.join(LAYOUTS)}")
    data = read_quads(source)
    clips, when = select_clips(read_clips(data), at=at, between=between)
    first, last = clips[0].index, clips[-1].index
    what = f"clip {first}" if len(clips) == 1 else f"{len(clips)} clips ({first}–{last})"
    scene = build_scene(data, clips, f"rsk dynamic graph · {what} · {when}", ontology=ontology)
    dot = scene_dot(scene, layout=layout)
    if fmt == "dot":
        return dot.encode()
    return render_dot(dot, fmt=fmt, layout=layout)

