"""WordNet 3.0 synsets of the ontology's classes, read from its skos:exactMatch / skos:closeMatch.

    synset_matches()["n04557648"]   # (SynsetMatch(term=rs:WaterBottle, kind='exact', ...), rs:HardBottle close, ...)

The ontology file is the only copy of the mapping: an object or manipulator class carries
`skos:exactMatch` (the synset means what the class means) or `skos:closeMatch` (an overlapping concept,
evidence for the class) to a WordNet 3.0 noun synset IRI `http://wordnet-rdf.princeton.edu/wn30/<offset>-n`.
An ImageNet-1k class id is `n<offset>`, so a classifier's synset reaches the classes by `wnid`. See
docs/ontology.md for the rule that decides exact or close.
"""
from __future__ import annotations

import re
import weakref
from dataclasses import dataclass

from rdflib import OWL, RDFS, SKOS, BNode, Graph, URIRef

__all__ = ["WN30", "SynsetMatch", "synset_matches", "synset_iri", "wnid", "ancestors"]

WN30 = "http://wordnet-rdf.princeton.edu/wn30/"
_KINDS = ((SKOS.exactMatch, "exact"), (SKOS.closeMatch, "close"))
_IRI = re.compile(re.escape(WN30) + r"(\d{8})-n")
_ID = re.compile(r"n?(\d{8})(?:-n)?")


@dataclass(frozen=True)
class SynsetMatch:
    """One class a synset stands for, and how closely (`exact` or `close`)."""

    term: URIRef
    kind: str  # "exact" | "close"
    synset: URIRef


def synset_iri(synset: str) -> URIRef:
    """`n04557648`, `04557648-n` or `04557648` -> the WordNet 3.0 IRI rsk uses."""
    match = _ID.fullmatch(synset.strip())
    if match is None:
        raise ValueError(f"{synset!r} is not a WordNet noun synset id (expected n + 8 digits, e.g. n04557648)")
    return URIRef(f"{WN30}{match.group(1)}-n")


def wnid(iri: str) -> str | None:
    """A WordNet 3.0 synset IRI -> its ImageNet-style id `n<offset>`; None for any other IRI."""
    match = _IRI.fullmatch(str(iri))
    return f"n{match.group(1)}" if match else None


def synset_matches(ontology: Graph | None = None) -> dict[str, tuple[SynsetMatch, ...]]:
    """{wnid: the classes it stands for, exact matches first}, for every WordNet 3.0 synset mapped."""
    if ontology is None:
        from rsk.kb.ontology.index import load_graph

        ontology = load_graph(None)
    key = id(ontology)
    entry = _CACHE.get(key)
    if entry is not None and entry[0] == len(ontology):
        return dict(entry[1])
    found: dict[str, list[SynsetMatch]] = {}
    for prop, kind in _KINDS:
        for term, target in ontology.subject_objects(prop):
            synset = wnid(target)
            if synset is not None and isinstance(term, URIRef):
                found.setdefault(synset, []).append(SynsetMatch(term, kind, URIRef(target)))
    result = {k: tuple(sorted(v, key=lambda m: (m.kind != "exact", str(m.term)))) for k, v in sorted(found.items())}
    if entry is None:
        weakref.finalize(ontology, _CACHE.pop, key, None)
    _CACHE[key] = (len(ontology), result)
    return dict(result)


def ancestors(term: URIRef, ontology: Graph | None = None) -> tuple[URIRef, ...]:
    """The told named superclasses of `term`, nearest first (the named parts of its equivalent
    intersections count, so `Carton ≡ Box ⊓ ∃hasMaterial.Paper` has Box); HermiT's inferred ones
    (BeerGlass ⊑ GlassCup) are not here. The ontology's one index answers (Ontology.lineage)."""
    from rsk.kb.ontology.index import Ontology

    return Ontology.load().lineage(term) if ontology is None else Ontology.of(ontology).lineage(term)


_CACHE: dict[int, tuple[int, dict[str, tuple[SynsetMatch, ...]]]] = {}
