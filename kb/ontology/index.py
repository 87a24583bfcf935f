"""The ontology as one index: terms, labels, the class hierarchy, restrictions, mappings and the
signatures of actions, shared by linking, G_e, drawing, lint, the state of a run and the rules.

    onto = Ontology.load()                # the bundled ontology; from a JSON cache when unchanged
    onto.ancestors(RS.GlassCup)           # frozenset({rs:Cup, rs:Container, rs:PhysicalObject, ...})
    onto.signature(RS.Pouring).role_edges # {rs:hasSource: rs:pouredFrom, rs:hasDestination: rs:pouredInto}

Built once from the ontology's triples (rdflib), then held in plain dicts of IRI strings; the public
methods take and return rdflib terms. For a file, the index is cached on disk as JSON keyed by the
SHA-256 of the file's bytes, under `$RSK_CACHE_DIR/ontology/` (default `~/.cache/rsk/ontology/`),
so a process that only links words (`rsk caption`'s start) reads the JSON instead of parsing the
RDF/XML. The rdflib graph itself is built only when something asks for `.graph` (G_e does), or
`load_graph`: from the file's triples, cached as JSON the same way (`ontology/triples/`), else parsed.

Hierarchy: the told named superclasses of a class are its `rdfs:subClassOf` classes, the classes it
is `owl:equivalentClass` to (either way round) and the named parts of an intersection it is a
subclass of or equivalent to (`PaperCup ≡ Cup ⊓ ∃hasMaterial.Paper` is under `Cup`), as OWL 2 RL's
scm-int. With `inferred=True` the subsumptions HermiT infers are added, read from the cached
reasoner report (rsk.kb.ontology.reasoner), never by a second HermiT integration.

Action signatures are read from the ontology: an action is a class under `rs:Action`; the roles it
takes are the sub-properties of `rs:hasParticipant` its restrictions (told, inherited) name, the
ones it requires are its `some` restrictions; the binary edges it yields are its `rs:agentEdge`
(agent -> patient), `rs:sourceEdge` and `rs:destinationEdge` (patient -> that role's filler)
annotations; its command words are its plain `skos:altLabel`s.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import weakref
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable

from rdflib import OWL, RDF, RDFS, SKOS, BNode, Graph, Literal, URIRef
from rdflib.util import guess_format

from rsk.errors import OntologyLoadError, ReasonerError
from rsk.kb.cachefile import is_iri, read_json, write_atomic
from rsk.kb.ontology.names import local_name, normalise, split_name
from rsk.kb.resources import ONTOLOGY_NS
from rsk.kb.safe_parse import parse_rdflib

__all__ = ["Ontology", "ActionSignature", "load_graph", "local_name", "cache_dir", "ROLE_ORDER"]

CACHE_VERSION = "ontology-index-2"  # bumped when the JSON's layout or meaning changes

_RS = ONTOLOGY_NS
ACTION = _RS + "Action"
HAS_PARTICIPANT = _RS + "hasParticipant"
ACTS_ON = _RS + "actsOn"
# annotation property -> the role whose filler the edge points at (None: the agent -> patient edge)
EDGE_ANNOTATIONS = {_RS + "agentEdge": None, _RS + "sourceEdge": _RS + "hasSource",
                    _RS + "destinationEdge": _RS + "hasDestination"}
ROLE_ORDER = tuple(_RS + r for r in ("hasAgent", "hasPatient", "hasSource", "hasDestination", "hasInstrument"))

# Which kind of term wins when one name belongs to several (linking): classes are what tokens denote.
_RANK = {str(OWL.Class): 0, str(RDFS.Class): 0, str(OWL.NamedIndividual): 1, str(OWL.ObjectProperty): 2,
         str(OWL.DatatypeProperty): 2, str(OWL.AnnotationProperty): 3, str(RDF.Property): 3}
_KIND = {str(OWL.Class): "class", str(RDFS.Class): "class", str(OWL.NamedIndividual): "individual",
         str(OWL.ObjectProperty): "property", str(OWL.DatatypeProperty): "property",
         str(OWL.AnnotationProperty): "property", str(RDF.Property): "property"}
_LABELS = {str(RDFS.label): "label", str(SKOS.prefLabel): "prefLabel", str(SKOS.altLabel): "altLabel",
           _RS + "commandWord": "commandWord"}  # rs:commandWord ⊑ skos:altLabel: the one caption word
_MAPPINGS = {str(SKOS.exactMatch): "exact", str(SKOS.closeMatch): "close",
             str(SKOS.broadMatch): "broad", str(SKOS.narrowMatch): "narrow"}
_QUANTIFIERS = {str(OWL.someValuesFrom): "some", str(OWL.allValuesFrom): "only", str(OWL.hasValue): "value"}


def cache_dir() -> Path:
    """Where index files live: $RSK_CACHE_DIR/ontology, else ~/.cache/rsk/ontology (the
    folder the backbone's ONNX export and the reasoner's reports share)."""
    return Path(os.environ.get("RSK_CACHE_DIR") or Path.home() / ".cache" / "rsk") / "ontology"


# ---------------------------------------------------------------------------------------------
# loading the graph


def load_graph(path: str | Path | None = None) -> Graph:
    """The ontology at `path` (RDF/XML, Turtle, N-Triples, ...) or the bundled one when None.

    Cached by path and modification time; the graph is shared, so do not change it.
    """
    if path is None:
        from rsk.kb.resources import ontology_file

        with ontology_file() as bundled:
            return load_graph(bundled)
    path = Path(path)
    try:
        stat = path.stat()
    except OSError as exc:
        raise OntologyLoadError(f"{path}: cannot read ontology ({exc.strerror}); check the path") from None
    return _load(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=16)
def _load(path: str, mtime_ns: int, size: int) -> Graph:
    fmt = guess_format(path) or "xml"
    if path.endswith((".owl", ".rdf")):
        fmt = "xml"
    digest = _digest(Path(path), size, fmt)
    graph = _cached_graph(digest) if digest is not None else None
    if graph is None:
        graph = _parse(path, fmt)
        if digest is not None:
            _write_cache(_graph_cache_file(digest), _graph_data(graph, digest))
    _GRAPH_FILES[id(graph)] = Path(path)  # so Ontology.of(graph) is the file's (cached) index
    weakref.finalize(graph, _GRAPH_FILES.pop, id(graph), None)
    return graph


def _parse(path: str, fmt: str) -> Graph:
    graph = Graph()
    try:
        parse_rdflib(graph, path, fmt, error=OntologyLoadError)  # bounded, nothing fetched
    except OntologyLoadError:
        raise
    except Exception as exc:  # rdflib raises parser-specific types; all mean "not loadable"
        line = _error_line(exc)
        where = f"{path}:{line}" if line else path
        reason = getattr(exc, "_why", None) or (str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        raise OntologyLoadError(
            f"{where}: not a well-formed {fmt} ontology ({reason[:160]}); fix the file or re-export it"
        ) from None
    if len(graph) == 0:
        raise OntologyLoadError(f"{path}: no triples in the file; is it an ontology?")
    return graph


# The parsed triples of a file, cached as JSON keyed by the SHA-256 of its bytes (no pickles): rebuilding
# the graph from it takes a tenth of parsing the RDF/XML again (about 35 ms against 0.3 s for the bundled
# ontology's 3,000 triples), which every process that names clips or writes G_e pays. Only files the
# bounded parser accepted are cached, and only formats whose acceptance depends on the bytes alone
# (a JSON-LD file's local contexts depend on --allow-imports, so it is always parsed).
GRAPH_CACHE_VERSION = "ontology-triples-1"
GRAPH_CACHE_MAX_BYTES = 64 << 20  # larger files are parsed each time (their JSON would be larger still)


def _digest(path: Path, size: int, fmt: str) -> str | None:
    """The SHA-256 of a file that may be served from the triple cache, else None."""
    from rsk.kb.safe_parse import max_bytes

    if fmt == "json-ld" or size > min(GRAPH_CACHE_MAX_BYTES, max_bytes()):
        return None
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None  # the parser words the error


def _graph_cache_file(digest: str) -> Path:
    return cache_dir() / "triples" / f"{digest[:40]}.json"


def _graph_data(graph: Graph, digest: str) -> dict:
    """A graph as JSON: a table of terms (an IRI string, ["b", id], ["l", text, datatype, lang]) and
    the triples as a flat list of indices into it."""
    index: dict = {}
    terms: list = []
    flat: list[int] = []
    for triple in graph:
        for term in triple:
            i = index.get(term)
            if i is None:
                i = index[term] = len(terms)
                if isinstance(term, URIRef):
                    terms.append(str(term))
                elif isinstance(term, BNode):
                    terms.append(["b", str(term)])
                else:
                    terms.append(["l", str(term), str(term.datatype or ""), term.language or ""])
            flat.append(i)
    return {"version": GRAPH_CACHE_VERSION, "sha256": digest, "namespaces": [[p, str(ns)] for p, ns in graph.namespaces()],
            "terms": terms, "triples": flat}


def _cached_graph(digest: str) -> Graph | None:
    """The graph of a file from the triple cache, or None (no cache, a damaged or foreign one)."""
    from rsk.kb.safe_parse import max_triples

    try:
        data = json.loads(_graph_cache_file(digest).read_text(encoding="utf-8"))
        if data.get("version") != GRAPH_CACHE_VERSION or data.get("sha256") != digest:
            return None
        terms = []
        for item in data["terms"]:
            if isinstance(item, str):
                terms.append(URIRef(item))
            elif item[0] == "b":
                terms.append(BNode())  # fresh, as a parse makes them: graphs of two loads share none
            else:
                _, text, datatype, lang = item
                terms.append(Literal(text, datatype=URIRef(datatype) if datatype else None, lang=lang or None))
        flat = data["triples"]
        if len(flat) % 3 or not flat or len(flat) // 3 > max_triples():
            return None
        graph = Graph()
        for prefix, namespace in data["namespaces"]:
            graph.bind(prefix, namespace, override=True, replace=True)
        graph.addN((terms[flat[i]], terms[flat[i + 1]], terms[flat[i + 2]], graph) for i in range(0, len(flat), 3))
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return None
    return graph


def _error_line(exc: Exception) -> int | None:
    text, index = getattr(exc, "_str", None), getattr(exc, "_i", None)
    if isinstance(text, (bytes, str)) and isinstance(index, int):  # rdflib's Turtle BadSyntax
        return text[:index].count(b"\n" if isinstance(text, bytes) else "\n") + 1
    for attr in ("getLineNumber", "lineno", "line"):
        value = getattr(exc, attr, None)
        if callable(value):
            try:
                value = value()
            except Exception:
                value = None
        if isinstance(value, int) and value > 0:
            return value
    return None


# ---------------------------------------------------------------------------------------------
# the index


@dataclass(frozen=True)
class ActionSignature:
    """What an action class takes and yields, as the ontology states it."""

    action: URIRef
    words: tuple[str, ...]  # its command-language words (plain skos:altLabels)
    roles: tuple[URIRef, ...]  # role properties it takes (rs:hasAgent, rs:hasPatient, ...)
    required: tuple[tuple[URIRef, URIRef], ...]  # (role, filler class) of its `some` restrictions
    agent_edge: URIRef | None  # the binary edge agent -> patient (rs:grasps), if any
    role_edges: tuple[tuple[URIRef, URIRef], ...] = ()  # (role, edge patient -> that role's filler)

    def edge_for(self, role: URIRef) -> URIRef | None:
        return dict(self.role_edges).get(role)


def _items(graph: Graph, node) -> list:
    """The members of an RDF list (cycles and broken lists end it)."""
    out, seen = [], set()
    while node is not None and node != RDF.nil and node not in seen:
        seen.add(node)
        first = graph.value(node, RDF.first)
        if first is not None:
            out.append(first)
        node = graph.value(node, RDF.rest)
    return out


def _build(graph: Graph) -> dict:
    """The index data of a graph: plain JSON-able dicts of IRI strings."""
    namespaces = {p: str(ns) for p, ns in graph.namespaces() if p}
    declared: dict[str, set[str]] = {}
    rank: dict[str, int] = {}
    typed: set[str] = set()
    for s, o in graph.subject_objects(RDF.type):
        if isinstance(s, URIRef):
            typed.add(str(s))
            if str(o) in _RANK:
                declared.setdefault(str(s), set()).add(_KIND[str(o)])
                rank[str(s)] = min(rank.get(str(s), 9), _RANK[str(o)])
    labels: list[list[str]] = []
    for prop, short in _LABELS.items():
        for s, text in graph.subject_objects(URIRef(prop)):
            if isinstance(s, URIRef) and isinstance(text, Literal):
                labels.append([str(s), short, str(text), text.language or ""])
    labels.sort()
    for s, _, _, _ in labels:
        rank.setdefault(s, 4 if s in typed else 5)

    parents: dict[str, set[str]] = {}
    restrictions: dict[str, set[tuple[str, str, str]]] = {}

    def restriction(owner: str, node) -> None:
        prop = graph.value(node, OWL.onProperty)
        if not isinstance(prop, URIRef):
            return
        for pred, word in _QUANTIFIERS.items():
            filler = graph.value(node, URIRef(pred))
            if filler is not None:  # an anonymous filler is kept as "": the role is still taken
                named = str(filler) if isinstance(filler, URIRef) else ""
                restrictions.setdefault(owner, set()).add((str(prop), word, named))

    def up(owner: str, expr, seen: set) -> None:
        """A told superclass expression of `owner`: named, an intersection, or a restriction."""
        if isinstance(expr, URIRef):
            if str(expr) != owner:
                parents.setdefault(owner, set()).add(str(expr))
            return
        if expr in seen:
            return
        seen.add(expr)
        for members in graph.objects(expr, OWL.intersectionOf):
            for part in _items(graph, members):
                up(owner, part, seen)
        if (expr, OWL.onProperty, None) in graph:
            restriction(owner, expr)

    for c, sup in graph.subject_objects(RDFS.subClassOf):
        if isinstance(c, URIRef):
            up(str(c), sup, set())
    for c, eq in graph.subject_objects(OWL.equivalentClass):
        if isinstance(c, URIRef):
            up(str(c), eq, set())
        if isinstance(eq, URIRef):
            up(str(eq), c, set())

    subproperties: dict[str, set[str]] = {}
    for p, sup in graph.subject_objects(RDFS.subPropertyOf):
        if isinstance(p, URIRef) and isinstance(sup, URIRef) and p != sup:
            subproperties.setdefault(str(p), set()).add(str(sup))
    mappings: dict[str, list[list[str]]] = {}
    for prop, kind in _MAPPINGS.items():
        for s, o in graph.subject_objects(URIRef(prop)):
            if isinstance(s, URIRef) and isinstance(o, URIRef):
                mappings.setdefault(str(s), []).append([kind, str(o)])
    edges: dict[str, dict[str, str]] = {}
    for prop in EDGE_ANNOTATIONS:
        for s, o in graph.subject_objects(URIRef(prop)):
            if isinstance(s, URIRef) and isinstance(o, URIRef):
                edges.setdefault(str(s), {})[prop] = str(o)
    return {
        "namespaces": namespaces,
        "rank": rank,
        "declared": {k: sorted(v) for k, v in declared.items()},
        "labels": labels,
        "parents": {k: sorted(v) for k, v in parents.items()},
        "restrictions": {k: sorted(map(list, v)) for k, v in restrictions.items()},
        "subproperties": {k: sorted(v) for k, v in subproperties.items()},
        "mappings": {k: sorted(v) for k, v in mappings.items()},
        "edges": edges,
    }


class Ontology:
    """One ontology's index (see the module docstring); build it with `load`, `of` or `merged`."""

    def __init__(self, data: dict, *, path: Path | None = None, graph: Graph | None = None,
                 digest: str | None = None):
        self.path = path
        self.digest = digest
        self._graph = graph
        self.namespaces: dict[str, str] = dict(data["namespaces"])
        self._rank: dict[str, int] = dict(data["rank"])
        self._declared: dict[str, tuple[str, ...]] = {k: tuple(v) for k, v in data["declared"].items()}
        self._labels: list[tuple[str, str, str, str]] = [tuple(x) for x in data["labels"]]
        self._parents: dict[str, tuple[str, ...]] = {k: tuple(v) for k, v in data["parents"].items()}
        self._restrictions = {k: tuple(tuple(r) for r in v) for k, v in data["restrictions"].items()}
        self._subproperties = {k: tuple(v) for k, v in data["subproperties"].items()}
        self._mappings = {k: tuple(tuple(m) for m in v) for k, v in data["mappings"].items()}
        self._edges: dict[str, dict[str, str]] = {k: dict(v) for k, v in data["edges"].items()}
        self._inferred: dict[str, tuple[str, ...]] | None = None
        self._ancestors: dict[tuple[str, bool], frozenset[str]] = {}
        self._by_label: dict[str, set[str]] | None = None
        self._children: dict[str, set[str]] | None = None
        self._signatures: dict[str, ActionSignature | None] = {}
        self._action_words: dict[str, URIRef] | None = None
        self._term_labels: dict[str, list[tuple[str, str, str]]] | None = None  # term -> its labels
        self._role_words: dict[str, URIRef] | None = None
        self._data = data

    # --- construction --------------------------------------------------------------------------

    @classmethod
    def load(cls, path: str | Path | None = None, *, use_cache: bool = True) -> "Ontology":
        """The index of an ontology file (the bundled one when None), from the JSON cache when the
        file's bytes are unchanged; one object per file content per process."""
        if path is None:
            from rsk.kb import resources

            # Every parse asks for the bundled index: finding the resource costs 70 µs, a stat 7 µs.
            # Keyed by the finder itself, so a test or an install that replaces it is seen.
            key = (resources.ontology_resource, use_cache)
            hit = _BUNDLED.get(key)
            if hit is not None and _stat_key(hit[0]) == hit[1]:
                return hit[2]
            with resources.ontology_file() as bundled:
                onto = cls.load(bundled, use_cache=use_cache)
                _BUNDLED[key] = (str(bundled), _stat_key(str(bundled)), onto)
            return onto
        path = Path(path)
        try:
            stat = path.stat()
            seen = (str(path.resolve()), stat.st_mtime_ns, stat.st_size, use_cache)
            hit = _STAT.get(seen)  # unchanged since this process last read it: no need to hash it
            if hit is not None:
                return hit
            content = path.read_bytes()
        except OSError as exc:
            raise OntologyLoadError(f"{path}: cannot read ontology ({exc.strerror}); check the path") from None
        digest = hashlib.sha256(content).hexdigest()
        key = (str(path.resolve()), digest, use_cache)
        hit = _LOADED.get(key)
        if hit is None:
            hit = _LOADED[key] = cls._from_file(path, digest, use_cache)
        _STAT[seen] = hit
        return hit

    @classmethod
    def _from_file(cls, path: Path, digest: str, use_cache: bool) -> "Ontology":
        cached = cache_dir() / f"{digest[:40]}.json"
        if use_cache:
            data = read_json(cached)
            if isinstance(data, dict) and data.get("version") == CACHE_VERSION and data.get("sha256") == digest \
                    and valid_index(data.get("index")):
                return cls(data["index"], path=path, digest=digest)
            # no cache, or a damaged, foreign or forged one: build it again (and replace it)
        graph = load_graph(path)
        data = _build(graph)
        if use_cache:
            _write_cache(cached, {"version": CACHE_VERSION, "sha256": digest, "source": str(path), "index": data})
        return cls(data, path=path, graph=graph, digest=digest)

    @classmethod
    def of(cls, graph: Graph) -> "Ontology":
        """The index of an rdflib graph, one per graph object (rebuilt if the graph changed size)."""
        key = id(graph)
        entry = _OF_GRAPH.get(key)
        if entry is not None and entry[0] == len(graph):
            return entry[1]
        path = _GRAPH_FILES.get(key)
        if path is not None and entry is None:  # a file's graph: its index knows the file (HermiT's cache)
            onto = cls.load(path)
            if onto._graph is None:
                onto._graph = graph
            if onto._graph is graph:
                _OF_GRAPH[key] = (len(graph), onto)
                return onto
        onto = cls(_build(graph), graph=graph)
        if entry is None:
            weakref.finalize(graph, _OF_GRAPH.pop, key, None)
        _OF_GRAPH[key] = (len(graph), onto)
        return onto

    @classmethod
    def merged(cls, parts: Iterable["Ontology"]) -> "Ontology":
        """One index over several (a run's own ontology graph and the bundled file, say)."""
        parts = list(parts)
        data = {"namespaces": {}, "rank": {}, "declared": {}, "labels": [], "parents": {},
                "restrictions": {}, "subproperties": {}, "mappings": {}, "edges": {}}
        for part in parts:
            d = part._data
            for prefix, ns in d["namespaces"].items():
                data["namespaces"].setdefault(prefix, ns)
            for term, r in d["rank"].items():
                data["rank"][term] = min(r, data["rank"].get(term, 9))
            for key in ("declared", "parents", "restrictions", "subproperties", "mappings"):
                for term, values in d[key].items():
                    merged = data[key].setdefault(term, [])
                    merged.extend(v for v in values if v not in merged)
            data["labels"].extend(x for x in d["labels"])
            for term, values in d["edges"].items():
                data["edges"].setdefault(term, {}).update(values)
        data["labels"] = sorted({tuple(x) for x in data["labels"]})
        graph = parts[0]._graph if len(parts) == 1 else None
        return cls(data, graph=graph)

    @property
    def graph(self) -> Graph:
        """The ontology's rdflib graph (parsed on first use when the index came from the cache)."""
        if self._graph is None:
            if self.path is None:
                raise OntologyLoadError("this ontology index was merged from several graphs; it has no single graph")
            self._graph = load_graph(self.path)
        return self._graph

    # --- terms and names -----------------------------------------------------------------------

    def terms(self) -> frozenset[URIRef]:
        """Every labelled or declared term."""
        return frozenset(map(URIRef, self._rank))

    def __contains__(self, term) -> bool:
        return str(term) in self._rank

    def rank(self, term) -> int:
        """0 class, 1 individual, 2 object/datatype property, 3 annotation property, 4 other typed
        term, 5 a term with labels only (the linker prefers the lowest)."""
        return self._rank.get(str(term), 5)

    def kind(self, term) -> str | None:
        """"class", "individual" or "property" (the first that applies), or None when undeclared."""
        kinds = self._declared.get(str(term), ())
        for kind in ("individual", "property", "class"):
            if kind in kinds:
                return kind
        return None

    def classes(self) -> frozenset[URIRef]:
        return frozenset(URIRef(t) for t, kinds in self._declared.items() if "class" in kinds)

    def is_class(self, term) -> bool:
        return "class" in self._declared.get(str(term), ())

    def labels(self) -> list[tuple[URIRef, str, str, str]]:
        """(term, "label" | "prefLabel" | "altLabel", text, language) for every label, sorted."""
        return [(URIRef(t), kind, text, lang) for t, kind, text, lang in self._labels]

    def label(self, term, lang: str = "en") -> str | None:
        """The term's rdfs:label (in `lang` when it has one in it), else None."""
        found = [(x_lang != lang, text) for kind, text, x_lang in self._labels_of(term) if kind == "label"]
        return min(found)[1] if found else None

    def words(self, term) -> tuple[str, ...]:
        """The term's plain (untagged) skos:altLabels: its command-language words."""
        return tuple(text for kind, text, lang in self._labels_of(term) if kind == "altLabel" and not lang)

    def command_word(self, term) -> str | None:
        """The one word a caption uses for the term (its rs:commandWord), or None."""
        return next((text for kind, text, _ in self._labels_of(term) if kind == "commandWord"), None)

    def _labels_of(self, term) -> list[tuple[str, str, str]]:
        """(kind, text, language) of one term's labels, in the sorted order of `labels`."""
        if self._term_labels is None:
            by_term: dict[str, list[tuple[str, str, str]]] = {}
            for t, kind, text, lang in self._labels:
                by_term.setdefault(t, []).append((kind, text, lang))
            self._term_labels = by_term
        return self._term_labels.get(str(term), [])

    def classes_labelled(self, word: str) -> frozenset[URIRef]:
        """Classes whose label, preferred or alternative label is `word` (compared normalised:
        case, `_`, `-` and spaces do not matter)."""
        if self._by_label is None:
            index: dict[str, set[str]] = {}
            for t, _, text, _ in self._labels:
                if self.is_class(t):
                    index.setdefault(normalise(text), set()).add(t)
            self._by_label = index
        return frozenset(map(URIRef, self._by_label.get(normalise(word), ())))

    def mappings(self, term) -> tuple[tuple[str, URIRef], ...]:
        """("exact" | "close" | "broad" | "narrow", IRI) of the term's skos mappings (WordNet
        synsets, other ontologies)."""
        return tuple((kind, URIRef(iri)) for kind, iri in self._mappings.get(str(term), ()))

    def mapped(self, *kinds: str) -> tuple[tuple[URIRef, str, URIRef], ...]:
        """(term, kind, IRI) of every skos mapping of one of `kinds` (all kinds when none), sorted:
        what an outside vocabulary's id (a WordNet synset) stands for, read the other way round."""
        return tuple((URIRef(term), kind, URIRef(iri)) for term, found in sorted(self._mappings.items())
                     for kind, iri in found if not kinds or kind in kinds)

    # --- hierarchy -----------------------------------------------------------------------------

    def parents(self, cls, inferred: bool = False) -> frozenset[URIRef]:
        """Told named superclasses (and, with `inferred`, HermiT's inferred direct ones)."""
        found = set(self._parents.get(str(cls), ()))
        if inferred:
            found.update(self.inferred_parents().get(str(cls), ()))
        return frozenset(map(URIRef, found))

    def ancestors(self, cls, inferred: bool = False) -> frozenset[URIRef]:
        """Every named class above `cls` (not itself), told or with HermiT's inferences."""
        return frozenset(map(URIRef, self._ancestor_iris(str(cls), inferred)))

    def lineage(self, cls, inferred: bool = False) -> tuple[URIRef, ...]:
        """The named classes above `cls`, nearest first (breadth first, then by IRI), owl:Thing
        left out: the order a hierarchical decision walks up in (plastic bottle, bottle, ...)."""
        infer = self.inferred_parents() if inferred else {}
        seen: dict[str, None] = {}
        frontier = [str(cls)]
        while frontier:
            ups = sorted({u for node in frontier for u in (*self._parents.get(node, ()), *infer.get(node, ()))})
            frontier = [u for u in ups if u not in seen and u != str(cls) and u != str(OWL.Thing)]
            seen.update(dict.fromkeys(frontier))
        return tuple(map(URIRef, seen))

    def is_a(self, cls, ancestor) -> bool:
        """`cls` is `ancestor` or told to be under it."""
        return str(cls) == str(ancestor) or str(ancestor) in self._ancestor_iris(str(cls), False)

    def _ancestor_iris(self, cls: str, inferred: bool = False) -> frozenset[str]:
        key = (cls, inferred)
        hit = self._ancestors.get(key)
        if hit is None:
            infer = self.inferred_parents() if inferred else {}
            seen: set[str] = set()
            todo = [cls]
            while todo:
                current = todo.pop()
                for up in (*self._parents.get(current, ()), *infer.get(current, ())):
                    if up not in seen and up != cls:
                        seen.add(up)
                        todo.append(up)
            hit = self._ancestors[key] = frozenset(seen)
        return hit

    def descendants(self, cls) -> frozenset[URIRef]:
        """Every named class told to be under `cls`."""
        if self._children is None:
            children: dict[str, set[str]] = {}
            for sub, ups in self._parents.items():
                for up in ups:
                    children.setdefault(up, set()).add(sub)
            self._children = children
        seen: set[str] = set()
        todo = [str(cls)]
        while todo:
            for sub in self._children.get(todo.pop(), ()):
                if sub not in seen and sub != str(cls):
                    seen.add(sub)
                    todo.append(sub)
        return frozenset(map(URIRef, seen))

    def common_ancestor(self, *classes) -> URIRef | None:
        """The most specific class every one of `classes` is (or is under): the deepest shared
        class, ties broken by IRI; None when they share none (owl:Thing is not counted)."""
        if not classes:
            return None
        shared = None
        for c in classes:
            mine = {str(c), *self._ancestor_iris(str(c))}
            shared = mine if shared is None else shared & mine
        shared = {c for c in shared if c != str(OWL.Thing)}
        if not shared:
            return None
        # the most specific: not above any other shared class; then the deepest, then by IRI
        lowest = [c for c in shared if not any(c in self._ancestor_iris(o) for o in shared if o != c)]
        return URIRef(min(lowest, key=lambda c: (-len(self._ancestor_iris(c)), c)))

    def restrictions(self, cls, inherited: bool = True) -> tuple[tuple[URIRef, str, URIRef], ...]:
        """(property, "some" | "only" | "value", filler) of the told restrictions on `cls` with a
        named filler (and, with `inherited`, on its told ancestors), sorted."""
        owners = [str(cls), *sorted(self._ancestor_iris(str(cls)))] if inherited else [str(cls)]
        found = {r for o in owners for r in self._restrictions.get(o, ()) if r[2]}
        return tuple((URIRef(p), q, URIRef(f)) for p, q, f in sorted(found))

    def subproperties(self, prop) -> frozenset[URIRef]:
        """Every property told to be under `prop` (transitively), not itself."""
        seen: set[str] = set()
        changed = True
        while changed:
            changed = False
            for p, ups in self._subproperties.items():
                if p not in seen and (str(prop) in ups or seen.intersection(ups)):
                    seen.add(p)
                    changed = True
        seen.discard(str(prop))
        return frozenset(map(URIRef, seen))

    # --- roles and actions ---------------------------------------------------------------------

    def roles(self) -> tuple[URIRef, ...]:
        """The role properties: sub-properties of rs:hasParticipant, in rs:'s order then by IRI."""
        found = {str(p) for p in self.subproperties(HAS_PARTICIPANT)}
        return tuple(URIRef(p) for p in sorted(found, key=_role_key))

    def role_words(self) -> dict[str, URIRef]:
        """Command words naming a role (`from` -> rs:hasSource, `to` -> rs:hasDestination)."""
        if self._role_words is None:  # every parse asks: built once
            out = {}
            for role in self.roles():
                for word in self.words(role):
                    out[word] = role
            self._role_words = out
        return dict(self._role_words)

    def command_edges(self) -> frozenset[URIRef]:
        """The binary command edges: sub-properties of rs:actsOn and every action's agent edge."""
        found = set(self.subproperties(ACTS_ON))
        found.update(URIRef(e[a]) for e in self._edges.values() for a in e if EDGE_ANNOTATIONS[a] is None)
        return frozenset(found)

    def role_edges(self) -> frozenset[URIRef]:
        """The edges actions yield from their patient to another role's filler (rs:pouredFrom, ...)."""
        return frozenset(URIRef(e[a]) for e in self._edges.values() for a in e if EDGE_ANNOTATIONS[a] is not None)

    def actions(self) -> tuple[URIRef, ...]:
        """Classes under rs:Action, sorted by IRI."""
        return tuple(sorted(URIRef(c) for c, kinds in self._declared.items()
                            if "class" in kinds and ACTION in self._ancestor_iris(c)))

    def action_for_word(self, word: str) -> URIRef | None:
        """The action class whose command word is `word` (`grasp` -> rs:Grasping), or None."""
        if self._action_words is None:
            found: dict[str, URIRef] = {}
            for action in self.actions():
                for w in self.words(action):
                    found.setdefault(w, action)
            self._action_words = found
        return self._action_words.get(word)

    def signature(self, action) -> ActionSignature | None:
        """The signature of an action class (None for a class that is not under rs:Action)."""
        key = str(action)
        if key in self._signatures:
            return self._signatures[key]
        sig = None
        if ACTION in self._ancestor_iris(key):
            roles = {str(r) for r in self.roles()}
            lineage = [key, *self._by_depth(self._ancestor_iris(key))]
            taken, required = set(), {}
            for owner in lineage:
                for prop, quantifier, filler in self._restrictions.get(owner, ()):
                    if prop in roles:
                        taken.add(prop)
                        if quantifier == "some":
                            required.setdefault(prop, filler or str(OWL.Thing))
            edges: dict[str, str] = {}
            for owner in lineage:  # the nearest statement of each edge wins
                for annotation, value in self._edges.get(owner, {}).items():
                    edges.setdefault(annotation, value)
            agent_edge = next((v for a, v in edges.items() if EDGE_ANNOTATIONS[a] is None), None)
            role_edges = tuple(sorted((URIRef(EDGE_ANNOTATIONS[a]), URIRef(v)) for a, v in edges.items()
                                      if EDGE_ANNOTATIONS[a] is not None))
            taken.update(str(role) for role, _ in role_edges)
            sig = ActionSignature(
                URIRef(key), self.words(key), tuple(URIRef(r) for r in sorted(taken, key=_role_key)),
                tuple((URIRef(r), URIRef(f)) for r, f in sorted(required.items(), key=lambda x: _role_key(x[0]))),
                URIRef(agent_edge) if agent_edge else None, role_edges)
        self._signatures[key] = sig
        return sig

    def _by_depth(self, iris: Iterable[str]) -> list[str]:
        """Ancestors nearest first (fewest ancestors of their own last), then by IRI."""
        return sorted(iris, key=lambda c: (-len(self._ancestor_iris(c)), c))

    # --- HermiT --------------------------------------------------------------------------------

    def inferred_parents(self) -> dict[str, tuple[str, ...]]:
        """Named class -> the direct superclasses HermiT infers beyond the told ones (IRIs), from
        the reasoner's cached report; ReasonerError when the ontology is inconsistent."""
        if self._inferred is None:
            from rsk.kb.ontology import reasoner

            if self.path is not None:
                report = reasoner.check([self.path])
            else:
                with tempfile.TemporaryDirectory(prefix="rsk-index-") as tmp:
                    path = Path(tmp) / "ontology.nt"
                    local = Graph()
                    for triple in self.graph:
                        if triple[1] != OWL.imports:  # reason over what was loaded, never fetch
                            local.add(triple)
                    local.serialize(path, format="nt", encoding="utf-8")
                    report = reasoner.check([path])
            if not report.consistent:
                raise ReasonerError("HermiT: the ontology is inconsistent, so no hierarchy can be "
                                    "inferred; run `rsk reason` to see why")
            inferred: dict[str, list[str]] = {}
            for sub, sup in report.inferred:
                inferred.setdefault(sub, []).append(sup)
            self._inferred = {k: tuple(sorted(v)) for k, v in inferred.items()}
        return self._inferred

    def __repr__(self) -> str:
        where = self.path or "an rdflib graph"
        return f"<Ontology of {where}: {len(self._rank)} terms>"


_BUNDLED: dict = {}  # (resource finder, use_cache) -> (path, its stat key, index): the bundled file's index


def _stat_key(path: str) -> tuple[int, int] | None:
    """(mtime ns, size) of a file, None when it cannot be read (a zip install's temporary copy)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def _role_key(iri: str) -> tuple[int, str]:
    return (ROLE_ORDER.index(iri) if iri in ROLE_ORDER else len(ROLE_ORDER), iri)


def _write_cache(path: Path, data: dict) -> None:
    """Best effort, atomically: a read-only cache only costs the next process its speed."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(data, separators=(",", ":")).encode())
    except OSError:
        pass


def valid_index(data) -> bool:
    """Whether index data read back from a cache file has the layout `_build` writes, every term an
    IRI (terms are written into SPARQL and N-Triples as <term>) and every rank a small int: a cache
    file is untrusted input (another process, a full disk or a person may have written it)."""
    if not isinstance(data, dict) or set(data) != _INDEX_KEYS:
        return False

    def strings(value, iri: bool = False, empty: bool = False) -> bool:
        return isinstance(value, list) and all(is_iri(v) or (empty and v == "") if iri else isinstance(v, str)
                                               for v in value)

    def table(value, check) -> bool:
        return isinstance(value, dict) and all(is_iri(k) and check(v) for k, v in value.items())

    def row(value, width: int) -> bool:
        return isinstance(value, list) and len(value) == width and all(isinstance(v, str) for v in value)

    return (isinstance(data["namespaces"], dict)
            and all(isinstance(k, str) and isinstance(v, str) for k, v in data["namespaces"].items())
            and table(data["rank"], lambda r: isinstance(r, int) and not isinstance(r, bool) and 0 <= r <= 9)
            and table(data["declared"], lambda v: strings(v) and set(v) <= set(_KIND.values()))
            and isinstance(data["labels"], list)
            and all(row(x, 4) and is_iri(x[0]) and x[1] in _LABELS.values() for x in data["labels"])
            and table(data["parents"], lambda v: strings(v, iri=True))
            and table(data["restrictions"], lambda v: isinstance(v, list) and all(
                row(r, 3) and is_iri(r[0]) and r[1] in _QUANTIFIERS.values() and (r[2] == "" or is_iri(r[2])) for r in v))
            and table(data["subproperties"], lambda v: strings(v, iri=True))
            and table(data["mappings"], lambda v: isinstance(v, list) and all(row(m, 2) and m[0] in _MAPPINGS.values() and is_iri(m[1]) for m in v))
            and table(data["edges"], lambda v: isinstance(v, dict) and all(
                k in EDGE_ANNOTATIONS and is_iri(o) for k, o in v.items())))


_INDEX_KEYS = {"namespaces", "rank", "declared", "labels", "parents", "restrictions", "subproperties", "mappings",
               "edges"}


_LOADED: dict[tuple, Ontology] = {}
_STAT: dict[tuple, Ontology] = {}  # (path, mtime, size, use_cache) -> the index read then
_GRAPH_FILES: dict[int, Path] = {}  # graphs load_graph returned (kept alive by its lru cache)
_OF_GRAPH: dict[int, tuple[int, Ontology]] = {}
