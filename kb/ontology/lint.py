"""An ontology lint in the spirit of ROBOT's `report`: labels, comments, metadata, domains, types.

    report = lint(load_graph("ontology/robot_semantics.owl")); report.fails("warn")

Each check has a fixed severity (error, warn, info), as ROBOT's report profile does. Checks run
over rdflib triples only (no reasoner, no Java), so the whole report takes milliseconds.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from enum import Enum

from rdflib import OWL, RDF, RDFS, BNode, Graph, Literal, URIRef
from rdflib.namespace import DCTERMS, XSD

from rsk.kb.ontology.index import Ontology

BUILTIN_PREFIXES = (str(OWL), str(RDF), str(RDFS), str(XSD))
DC_ELEMENTS = "http://purl.org/dc/elements/1.1/"


class Severity(str, Enum):
    error = "error"
    warn = "warn"
    info = "info"

    @property
    def rank(self) -> int:
        return {"error": 3, "warn": 2, "info": 1}[self.value]


# check id -> (severity, what it means); the table is the documentation of the report
CHECKS: dict[str, tuple[Severity, str]] = {
    "missing_ontology_declaration": (Severity.error, "the file declares no owl:Ontology"),
    "missing_ontology_title": (Severity.error, "the ontology has no dcterms:title"),
    "missing_ontology_description": (Severity.error, "the ontology has no dcterms:description"),
    "missing_ontology_license": (Severity.error, "the ontology has no dcterms:license"),
    "missing_version_iri": (Severity.warn, "the ontology has no owl:versionIRI"),
    "missing_label": (Severity.error, "an entity has no rdfs:label"),
    "duplicate_label": (Severity.error, "two entities share an rdfs:label"),
    "multiple_labels": (Severity.warn, "an entity has several rdfs:labels in one language"),
    "missing_comment": (Severity.warn, "an entity has no rdfs:comment"),
    "label_whitespace": (Severity.warn, "a label starts or ends with white space"),
    "missing_domain": (Severity.warn, "a property has no rdfs:domain"),
    "missing_range": (Severity.warn, "a property has no rdfs:range"),
    "individual_without_type": (Severity.warn, "a named individual has no class"),
    "missing_superclass": (Severity.info, "a class has no named superclass (a root of the taxonomy)"),
}


@dataclass(frozen=True)
class Problem:
    check: str
    severity: Severity
    subject: str  # IRI of the entity (or the ontology)
    message: str

    def as_row(self) -> list[str]:
        return [self.severity.value.upper(), self.check, self.subject, self.message]


@dataclass(frozen=True)
class LintReport:
    problems: tuple[Problem, ...] = ()
    entities: int = 0
    counts: dict[str, int] = field(default_factory=dict)

    def at_or_above(self, level: Severity | str) -> tuple[Problem, ...]:
        rank = Severity(level).rank
        return tuple(p for p in self.problems if p.severity.rank >= rank)

    def fails(self, level: Severity | str) -> bool:
        return bool(self.at_or_above(level))

    def to_dict(self) -> dict:
        return {
            "entities": self.entities,
            "counts": self.counts,
            "problems": [
                {"severity": p.severity.value, "check": p.check, "subject": p.subject, "message": p.message}
                for p in self.problems
            ],
        }


def lint(graph: Graph) -> LintReport:
    """Run every check of CHECKS over an ontology graph (it is only read)."""
    problems: list[Problem] = []

    def add(check: str, subject, message: str) -> None:
        problems.append(Problem(check, CHECKS[check][0], str(subject), message))

    _check_metadata(graph, add)
    entities = _entities(graph)
    onto = Ontology.of(graph)
    labels_by_text: dict[tuple[str, str], list[URIRef]] = defaultdict(list)
    for term, kind in sorted(entities.items()):
        labels = [o for o in graph.objects(term, RDFS.label) if isinstance(o, Literal)]
        if not labels:
            add("missing_label", term, f"{kind} {_short(graph, term)} has no rdfs:label")
        by_lang: dict[str, int] = defaultdict(int)
        for label in labels:
            by_lang[label.language or ""] += 1
            labels_by_text[(str(label).strip().lower(), label.language or "")].append(term)
            if str(label) != str(label).strip():
                add("label_whitespace", term, f"label {str(label)!r} of {_short(graph, term)} has outer white space")
        for lang, n in by_lang.items():
            if n > 1:
                add("multiple_labels", term, f"{_short(graph, term)} has {n} rdfs:labels in language {lang or 'none'!r}")
        if kind != "individual" and not any(isinstance(o, Literal) for o in graph.objects(term, RDFS.comment)):
            add("missing_comment", term, f"{kind} {_short(graph, term)} has no rdfs:comment")
        if kind in ("object property", "datatype property"):
            if not _inherited(graph, term, RDFS.domain):
                add("missing_domain", term, f"{kind} {_short(graph, term)} has no rdfs:domain")
            if not _inherited(graph, term, RDFS.range):
                add("missing_range", term, f"{kind} {_short(graph, term)} has no rdfs:range")
        elif kind == "class":
            if not [p for p in onto.parents(term) if p != OWL.Thing]:
                add("missing_superclass", term, f"class {_short(graph, term)} has no named superclass")
        elif kind == "individual":
            types = [t for t in graph.objects(term, RDF.type) if t != OWL.NamedIndividual]
            if not types:
                add("individual_without_type", term, f"individual {_short(graph, term)} has no class")
    for (text, lang), terms in sorted(labels_by_text.items()):
        if len(set(terms)) > 1:
            names = ", ".join(_short(graph, t) for t in sorted(set(terms)))
            for term in sorted(set(terms)):
                add("duplicate_label", term, f"label {text!r} is shared by {names}")
    problems.sort(key=lambda p: (-p.severity.rank, p.check, p.subject))
    counts = {s.value: sum(1 for p in problems if p.severity is s) for s in Severity}
    return LintReport(tuple(problems), len(entities), counts)


def _check_metadata(graph: Graph, add) -> None:
    ontologies = [o for o in graph.subjects(RDF.type, OWL.Ontology) if isinstance(o, URIRef)]
    if not ontologies:
        add("missing_ontology_declaration", "", "no owl:Ontology is declared; add one with the ontology's IRI")
        return
    for onto in ontologies:
        def has(*props) -> bool:
            return any(graph.value(onto, p) is not None for p in props)

        if not has(DCTERMS.title, URIRef(DC_ELEMENTS + "title")):
            add("missing_ontology_title", onto, f"ontology <{onto}> has no dcterms:title")
        if not has(DCTERMS.description, URIRef(DC_ELEMENTS + "description")):
            add("missing_ontology_description", onto, f"ontology <{onto}> has no dcterms:description")
        if not has(DCTERMS.license, URIRef(DC_ELEMENTS + "rights"), DCTERMS.rights):
            add("missing_ontology_license", onto, f"ontology <{onto}> has no dcterms:license")
        if not has(OWL.versionIRI):
            add("missing_version_iri", onto, f"ontology <{onto}> has no owl:versionIRI")


def _entities(graph: Graph) -> dict[URIRef, str]:
    kinds = [(OWL.Class, "class"), (RDFS.Class, "class"), (OWL.ObjectProperty, "object property"),
             (OWL.DatatypeProperty, "datatype property"), (OWL.NamedIndividual, "individual")]
    found: dict[URIRef, str] = {}
    for rdf_type, kind in kinds:
        for term in graph.subjects(RDF.type, rdf_type):
            if isinstance(term, URIRef) and not str(term).startswith(BUILTIN_PREFIXES):
                found.setdefault(term, kind)
    return found


def _inherited(graph: Graph, prop: URIRef, axiom: URIRef) -> bool:
    """A domain or range stated on the property, its inverse's range/domain, or a super-property."""
    seen, todo = set(), [prop]
    inverse_axiom = RDFS.range if axiom == RDFS.domain else RDFS.domain
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        if graph.value(p, axiom) is not None:
            return True
        for inv in list(graph.objects(p, OWL.inverseOf)) + list(graph.subjects(OWL.inverseOf, p)):
            if graph.value(inv, inverse_axiom) is not None:
                return True
        todo += [s for s in graph.objects(p, RDFS.subPropertyOf) if isinstance(s, URIRef)]
    return False


def _short(graph: Graph, term) -> str:
    if isinstance(term, BNode):
        return "_:" + str(term)
    try:
        prefix, _, name = graph.compute_qname(term, generate=False)
        return f"{prefix}:{name}" if prefix else name
    except (ValueError, KeyError):
        return f"<{term}>"
