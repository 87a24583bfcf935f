"""Entity linking: a command-language token to an ontology term, exact first, then close match.

    Linker.default().link("centric_mugg")   # Link(token='centric_mugg', term=rs:CentricMug, score=0.96, method='close')

An index of normalised names is built once per ontology (from its `Ontology` index, so linking the
bundled ontology reads a JSON cache instead of parsing the RDF/XML): every rdfs:label, skos:prefLabel
and skos:altLabel, then every local name split on CamelCase (`WAMArm` -> `wam arm`), so a foreign ontology
without labels (the authors' file) links too. Normalising lower-cases and treats `_`, `-` and spaces
alike. A token equal to a label is an `exact` link (score 1.0); otherwise the closest name by
difflib's ratio (the paper's close matching) is a `close` link when its score reaches the threshold
(0.8 by default) and no other term ties with it; anything else is `unknown` with `term=None`,
never a silent guess. The other way, `command_word(term, graph)` is the one word a caption uses for a
term (its `rs:commandWord`), so a recogniser that decides on a class writes the ontology's word for it.
"""
from __future__ import annotations

import difflib
import weakref
from dataclasses import dataclass

from rdflib import Graph, URIRef

from rsk.kb.ontology.index import Ontology
from rsk.kb.ontology.names import local_name, normalise, split_name

__all__ = ["Link", "Linker", "normalise", "split_name", "local_name", "command_word", "DEFAULT_THRESHOLD"]

DEFAULT_THRESHOLD = 0.8
_CACHE_SIZE = 65536


@dataclass(frozen=True)
class Link:
    """How one token was tied to the ontology; `term` is None when `method` is "unknown"."""

    token: str
    term: URIRef | None
    score: float
    method: str  # "exact" | "close" | "unknown"

    @property
    def known(self) -> bool:
        return self.term is not None


def command_word(term: URIRef, graph: Graph | Ontology) -> str | None:
    """The command-language word for `term` (`rs:commandWord`); None when the term has none."""
    onto = graph if isinstance(graph, Ontology) else Ontology.of(graph)
    return onto.command_word(term)


class Linker:
    """Links tokens to the terms of one ontology; build it once, link many times."""

    def __init__(self, ontology: Ontology | Graph, threshold: float = DEFAULT_THRESHOLD):
        if not 0.0 < threshold <= 1.0:
            raise ValueError(f"threshold must be in (0, 1], got {threshold}")
        self.ontology = ontology if isinstance(ontology, Ontology) else Ontology.of(ontology)
        self.threshold = threshold
        self._labels: dict[str, URIRef] = {}  # normalised label -> term (labels beat names)
        self._names: dict[str, URIRef] = {}  # split local name -> term
        self._terms: set[str] = set()
        self._build()
        self._keys = sorted(set(self._labels) | set(self._names))
        self._cache: dict[str, Link] = {}

    @property
    def graph(self) -> Graph:
        """The ontology's rdflib graph (parsed on first use when the index came from its cache)."""
        return self.ontology.graph

    @classmethod
    def default(cls) -> "Linker":
        """The linker of the bundled ontology, built once per process (from the index's cache)."""
        return cls.for_ontology(Ontology.load())

    @classmethod
    def for_graph(cls, graph: Graph) -> "Linker":
        """One shared linker per graph object (rebuilt if the graph changed size)."""
        return cls.for_ontology(Ontology.of(graph))

    @classmethod
    def for_ontology(cls, ontology: Ontology) -> "Linker":
        """One shared linker per Ontology index."""
        key = id(ontology)
        hit = _LINKERS.get(key)
        if hit is None:
            hit = _LINKERS[key] = cls(ontology)
            weakref.finalize(ontology, _LINKERS.pop, key, None)
        return hit

    def _rank(self, term: URIRef) -> tuple[int, str]:
        return (self.ontology.rank(term), str(term))

    def _build(self) -> None:
        onto = self.ontology
        candidates: dict[str, dict[str, set[URIRef]]] = {"label": {}, "name": {}}
        for term, _, text, _ in onto.labels():
            candidates["label"].setdefault(normalise(text), set()).add(term)
            self._terms.add(str(term))
        declared = [t for t in onto.terms() if onto.rank(t) <= 3]
        self._terms.update(map(str, declared))
        for term in declared:
            name = split_name(local_name(term))
            if name:
                candidates["name"].setdefault(name, set()).add(term)
        for kind, target in (("label", self._labels), ("name", self._names)):
            for key, terms in candidates[kind].items():
                target[key] = min(terms, key=self._rank)

    def _exact(self, key: str) -> URIRef | None:
        return self._labels.get(key) or self._names.get(key)

    def _resolve_iri(self, token: str) -> URIRef | None:
        """A CURIE (`rs:CentricMug`) or a full IRI naming a term of this ontology."""
        text = token.strip("<>")
        if "://" in text or text.startswith("urn:"):
            term = URIRef(text)
        elif ":" in text:
            prefix, _, name = text.partition(":")
            namespace = self.ontology.namespaces.get(prefix)
            if namespace is None:
                return None
            term = URIRef(str(namespace) + name)
        else:
            return None
        return term if str(term) in self._terms else None

    def _link(self, token: str) -> Link:
        term = self._resolve_iri(token)
        if term is not None:
            return Link(token, term, 1.0, "exact")
        key = normalise(token)
        term = self._exact(key) or self._exact(split_name(token))
        if term is not None:
            return Link(token, term, 1.0, "exact")
        # First only names that can reach the threshold (the quick bounds prune most of them);
        # the closest score of an unknown word is worth a second, full pass: it is rare and cached.
        best, best_terms = self._scan(key, self.threshold)
        if best >= self.threshold and len(best_terms) == 1:
            return Link(token, best_terms.pop(), round(best, 4), "close")
        if not best_terms:
            best, best_terms = self._scan(key, 0.0)
        score = round(best, 4)
        return Link(token, None, score, "unknown")

    def _scan(self, key: str, floor: float) -> tuple[float, set]:
        """The best difflib ratio of `key` over every name, at or above `floor`, and its terms."""
        best, terms = floor, set()
        matcher = difflib.SequenceMatcher(autojunk=False)
        matcher.set_seq2(key)
        for candidate in self._keys:
            matcher.set_seq1(candidate)
            if matcher.real_quick_ratio() < best or matcher.quick_ratio() < best:
                continue
            ratio = matcher.ratio()
            if ratio > best or (ratio == best and not terms):
                best, terms = ratio, {self._exact(candidate)}
            elif ratio == best:
                terms.add(self._exact(candidate))
        return (best, terms) if terms else (0.0, set())

    def link(self, token: str) -> Link:
        """The Link of one word (cached: a stream repeats its words)."""
        hit = self._cache.get(token)
        if hit is None:
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            hit = self._cache[token] = self._link(token)
        return hit

    def clear_cache(self) -> None:
        self._cache.clear()


_LINKERS: dict[int, Linker] = {}
