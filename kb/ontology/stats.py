"""Counts of an ontology (entities, restrictions by kind, axioms) and the OWL 2 profile it falls in.

    s = ontology_stats(load_graph()); s.classes, s.profile   # e.g. 92, "DL"

The profile check is syntactic, over the RDF triples: every class expression is visited in the
position it is used (sub-class side, super-class side, or both for equivalences) and each OWL 2
profile (EL, QL, RL) lists the constructs it does not allow there; OWL 2 DL additionally needs
declared entities, no term that is both an object and a datatype property, and only simple
properties in cardinality restrictions and functional/irreflexive/asymmetric characteristics.
What is not DL is OWL 2 Full. It follows the W3C profile tables closely but not completely (no
datatype-map or anonymous-individual checks), which is noted in `profile_notes`.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field

from rdflib import OWL, RDF, RDFS, BNode, Graph, Literal, URIRef
from rdflib.namespace import XSD

BUILTIN = (str(OWL), str(RDF), str(RDFS), str(XSD))
RESTRICTION_KINDS = {
    OWL.someValuesFrom: "some", OWL.allValuesFrom: "only", OWL.hasValue: "value", OWL.hasSelf: "self",
    OWL.minCardinality: "min", OWL.maxCardinality: "max", OWL.cardinality: "exactly",
    OWL.minQualifiedCardinality: "min", OWL.maxQualifiedCardinality: "max",
    OWL.qualifiedCardinality: "exactly",
}
CHARACTERISTICS = {
    OWL.FunctionalProperty: "functional", OWL.InverseFunctionalProperty: "inverse functional",
    OWL.TransitiveProperty: "transitive", OWL.SymmetricProperty: "symmetric",
    OWL.AsymmetricProperty: "asymmetric", OWL.ReflexiveProperty: "reflexive",
    OWL.IrreflexiveProperty: "irreflexive",
}
LOGICAL_PREDICATES = {
    RDFS.subClassOf: "SubClassOf", OWL.equivalentClass: "EquivalentClasses",
    OWL.disjointWith: "DisjointClasses", RDFS.subPropertyOf: "SubPropertyOf",
    OWL.inverseOf: "InverseProperties", RDFS.domain: "Domain", RDFS.range: "Range",
    OWL.propertyChainAxiom: "SubPropertyChainOf", OWL.disjointUnionOf: "DisjointUnion",
    OWL.equivalentProperty: "EquivalentProperties", OWL.propertyDisjointWith: "DisjointProperties",
    OWL.hasKey: "HasKey", OWL.sameAs: "SameIndividual", OWL.differentFrom: "DifferentIndividuals",
}


@dataclass(frozen=True)
class OntologyStats:
    iri: str | None
    classes: int
    object_properties: int
    data_properties: int
    annotation_properties: int
    individuals: int
    restrictions: dict[str, int]
    axioms: dict[str, int]
    logical_axioms: int
    annotation_assertions: int
    triples: int
    profile: str  # the most specific of EL/QL/RL that holds, else DL, else Full
    profiles: dict[str, list[str]] = field(default_factory=dict)  # profile -> reasons it does not hold
    within: list[str] = field(default_factory=list)  # every profile that holds, e.g. ["QL", "RL", "DL"]
    profile_notes: str = "syntactic check of constructs by position (W3C OWL 2 Profiles tables)"

    def to_dict(self) -> dict:
        return asdict(self)


def ontology_stats(graph: Graph) -> OntologyStats:
    """Count and classify an ontology graph (only read)."""
    def named(rdf_type) -> set[URIRef]:
        return {s for s in graph.subjects(RDF.type, rdf_type)
                if isinstance(s, URIRef) and not str(s).startswith(BUILTIN)}

    classes = named(OWL.Class) | named(RDFS.Class)
    object_props = named(OWL.ObjectProperty)
    data_props = named(OWL.DatatypeProperty)
    annotation_props = named(OWL.AnnotationProperty)
    declared_individuals = named(OWL.NamedIndividual)
    typed = {s for s, o in graph.subject_objects(RDF.type)
             if isinstance(s, URIRef) and isinstance(o, URIRef) and o in classes}
    individuals = declared_individuals | (typed - classes - object_props - data_props)

    restrictions: Counter[str] = Counter()
    for r in graph.subjects(RDF.type, OWL.Restriction):
        for pred, kind in RESTRICTION_KINDS.items():
            if graph.value(r, pred) is not None:
                restrictions[kind] += 1

    axioms: Counter[str] = Counter()
    for pred, name in LOGICAL_PREDICATES.items():
        axioms[name] += sum(1 for _ in graph.subject_objects(pred))
    axioms["DisjointClasses"] += sum(1 for _ in graph.subjects(RDF.type, OWL.AllDisjointClasses))
    axioms["DifferentIndividuals"] += sum(1 for _ in graph.subjects(RDF.type, OWL.AllDifferent))
    for char, _ in CHARACTERISTICS.items():
        n = sum(1 for s in graph.subjects(RDF.type, char) if isinstance(s, URIRef))
        if n:
            axioms["PropertyCharacteristic"] += n
    for ind in individuals:
        axioms["ClassAssertion"] += sum(1 for t in graph.objects(ind, RDF.type) if t in classes or isinstance(t, BNode))
        for p, o in graph.predicate_objects(ind):
            if p in object_props:
                axioms["ObjectPropertyAssertion"] += 1
            elif p in data_props:
                axioms["DataPropertyAssertion"] += 1
    annotation_assertions = sum(
        1 for s, p, o in graph if isinstance(s, URIRef) and (p in annotation_props or p in (
            RDFS.label, RDFS.comment, RDFS.seeAlso, RDFS.isDefinedBy, OWL.versionInfo)))

    reasons = _profile_reasons(graph, classes, object_props, data_props, annotation_props, individuals)
    profile = next((p for p in ("EL", "QL", "RL") if not reasons[p]), None)
    if profile is None:
        profile = "DL" if not reasons["DL"] else "Full"
    onto = next((s for s in graph.subjects(RDF.type, OWL.Ontology) if isinstance(s, URIRef)), None)
    return OntologyStats(
        iri=str(onto) if onto is not None else None, classes=len(classes),
        object_properties=len(object_props), data_properties=len(data_props),
        annotation_properties=len(annotation_props), individuals=len(individuals),
        restrictions=dict(sorted(restrictions.items())),
        axioms={k: v for k, v in sorted(axioms.items()) if v},
        logical_axioms=sum(axioms.values()), annotation_assertions=annotation_assertions,
        triples=len(graph), profile=profile, profiles={k: sorted(v) for k, v in reasons.items()},
        within=[p for p in ("EL", "QL", "RL", "DL") if not reasons[p]],
    )


# --- profiles -------------------------------------------------------------------------------------

def _profile_reasons(graph, classes, object_props, data_props, annotation_props, individuals):
    reasons: dict[str, set[str]] = {"EL": set(), "QL": set(), "RL": set(), "DL": set()}

    def visit(expr, sub: bool, sup: bool, depth: int = 0) -> None:
        """Record what the expression at this position rules out; sub/sup = position flags."""
        if isinstance(expr, URIRef) or depth > 50:
            return
        if (expr, RDF.type, OWL.Restriction) in graph:
            prop = graph.value(expr, OWL.onProperty)
            if isinstance(prop, BNode) or (prop is not None and (prop, OWL.inverseOf, None) in graph):
                reasons["EL"].add("inverse properties")
            for pred, kind in RESTRICTION_KINDS.items():
                filler = graph.value(expr, pred)
                if filler is None:
                    continue
                if kind == "some":
                    if sup:
                        reasons["RL"].add("someValuesFrom in a superclass")
                    if sub and filler != OWL.Thing:
                        reasons["QL"].add("someValuesFrom with a filler in a subclass")
                    if sup and not isinstance(filler, URIRef):
                        reasons["QL"].add("someValuesFrom with a complex filler")
                    visit(filler, sub, sup, depth + 1)
                elif kind == "only":
                    reasons["EL"].add("allValuesFrom")
                    reasons["QL"].add("allValuesFrom")
                    if sub:
                        reasons["RL"].add("allValuesFrom in a subclass")
                    visit(filler, sub, sup, depth + 1)
                elif kind == "value":
                    reasons["QL"].add("hasValue")
                elif kind == "self":
                    reasons["QL"].add("hasSelf")
                    reasons["RL"].add("hasSelf")
                else:
                    reasons["EL"].add("cardinality restrictions")
                    reasons["QL"].add("cardinality restrictions")
                    n = graph.value(expr, pred)
                    if sub or kind != "max" or (isinstance(n, Literal) and int(n) > 1):
                        reasons["RL"].add("cardinality other than max 0/1 in a superclass")
                    if prop in non_simple:
                        reasons["DL"].add(f"cardinality on non-simple property {prop}")
            return
        for pred, name in ((OWL.unionOf, "unionOf"), (OWL.intersectionOf, "intersectionOf"),
                           (OWL.oneOf, "oneOf"), (OWL.complementOf, "complementOf")):
            value = graph.value(expr, pred)
            if value is None:
                continue
            members = [value] if pred == OWL.complementOf else list(graph.items(value))
            if name == "unionOf":
                reasons["EL"].add("unionOf")
                reasons["QL"].add("unionOf")
                if sup:
                    reasons["RL"].add("unionOf in a superclass")
            elif name == "intersectionOf" and sub:
                reasons["QL"].add("intersectionOf in a subclass")
            elif name == "oneOf":
                reasons["QL"].add("oneOf")
                if len(members) > 1:
                    reasons["EL"].add("oneOf with several individuals")
                if sup:
                    reasons["RL"].add("oneOf in a superclass")
            elif name == "complementOf":
                reasons["EL"].add("complementOf")
                if sub:
                    reasons["QL"].add("complementOf in a subclass")
                    reasons["RL"].add("complementOf in a subclass")
                for m in members:
                    visit(m, sup, sub, depth + 1)  # negation swaps the positions
                continue
            for m in members:
                visit(m, sub, sup, depth + 1)

    # non-simple properties: transitive, with a chain, or above one of those
    non_simple = {p for p in graph.subjects(RDF.type, OWL.TransitiveProperty)}
    non_simple |= {p for p in graph.subjects(OWL.propertyChainAxiom, None)}
    changed = True
    while changed:
        changed = False
        for s, o in graph.subject_objects(RDFS.subPropertyOf):
            if s in non_simple and o not in non_simple:
                non_simple.add(o)
                changed = True

    for s, o in graph.subject_objects(RDFS.subClassOf):
        visit(s, True, False)
        visit(o, False, True)
    for s, o in graph.subject_objects(OWL.equivalentClass):
        for e in (s, o):
            visit(e, True, True)
        if not (isinstance(s, URIRef) or isinstance(o, URIRef)):
            reasons["QL"].add("equivalence of complex classes")
    for s, o in graph.subject_objects(RDFS.domain):
        visit(o, False, True)
    for s, o in graph.subject_objects(RDFS.range):
        visit(o, False, True)
    for ind in individuals:
        for t in graph.objects(ind, RDF.type):
            if isinstance(t, BNode):
                reasons["QL"].add("class assertion with a complex class")
                visit(t, False, True)

    for t, name in CHARACTERISTICS.items():
        for p in graph.subjects(RDF.type, t):
            if name == "functional" and p in object_props:
                reasons["EL"].add("functional object properties")
                reasons["QL"].add("functional properties")
            elif name == "functional":
                reasons["QL"].add("functional properties")
            elif name in ("inverse functional", "symmetric", "asymmetric", "irreflexive"):
                reasons["EL"].add(f"{name} properties")
            if name in ("inverse functional", "transitive"):
                reasons["QL"].add(f"{name} properties")
            if name == "reflexive":
                reasons["RL"].add("reflexive properties")
            if name in ("functional", "inverse functional", "asymmetric", "irreflexive") and p in non_simple:
                reasons["DL"].add(f"{name} on non-simple property {p}")
    if any(graph.subjects(OWL.inverseOf, None)):
        reasons["EL"].add("inverse properties")
    if any(graph.subjects(OWL.propertyChainAxiom, None)):
        reasons["QL"].add("property chains")
    if any(graph.subjects(OWL.hasKey, None)):
        reasons["QL"].add("keys")
    if any(graph.subjects(OWL.disjointUnionOf, None)):
        for p in ("EL", "QL", "RL"):
            reasons[p].add("disjointUnionOf")
    for s, o in graph.subject_objects(RDFS.range):
        if s in data_props and isinstance(o, BNode):
            reasons["EL"].add("datatype restrictions")
            reasons["QL"].add("datatype restrictions")
            reasons["RL"].add("datatype restrictions")

    # OWL 2 DL global restrictions that can be seen in the triples
    for p in object_props & data_props:
        reasons["DL"].add(f"{p} is both an object and a datatype property")
    declared = classes | object_props | data_props | annotation_props | individuals
    for r in graph.subjects(RDF.type, OWL.Restriction):
        prop = graph.value(r, OWL.onProperty)
        if isinstance(prop, URIRef) and not str(prop).startswith(BUILTIN) and prop not in declared:
            reasons["DL"].add(f"undeclared property {prop}")
    for pred in (RDFS.subClassOf, OWL.equivalentClass, OWL.disjointWith):
        for s, o in graph.subject_objects(pred):
            for c in (s, o):
                if isinstance(c, URIRef) and not str(c).startswith(BUILTIN) and c not in classes:
                    reasons["DL"].add(f"undeclared class {c}")
    if any(True for _ in graph.subjects(RDF.type, RDF.Property)) and not (object_props or data_props):
        reasons["DL"].add("rdf:Property without an OWL property type")
    for profile in ("EL", "QL", "RL"):
        reasons[profile] |= reasons["DL"]
    return reasons
