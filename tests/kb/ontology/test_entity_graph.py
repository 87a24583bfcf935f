"""G_e, the labelled directed graph of one entity: checked edge by edge and by graph isomorphism."""
from __future__ import annotations

import time

import networkx as nx
import pytest
from rdflib import OWL, RDF, Graph, Namespace, URIRef
from rdflib.compare import isomorphic

from rsk.errors import OntologyLoadError, UnknownEntityError, UsageError
from rsk.kb.ontology.terms import RS
from rsk.kb.ontology.knowledge import (entity_dot, entity_graph, entity_json, entity_rdf, entity_text,
                             entity_triples, load_graph, resolve_entity)

EX = Namespace("http://example.org/k#")
AUTHORS = Namespace("http://www.semanticweb.org/zone/ontologies/2019/11/object_onto#")
PREFIXES = """
@prefix owl: <http://www.w3.org/2002/07/owl#> . @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix xsd: <http://www.w3.org/2001/XMLSchema#> . @prefix skos: <http://www.w3.org/2004/02/skos/core#> .
@prefix ex: <http://example.org/k#> . @prefix a: <http://www.semanticweb.org/zone/ontologies/2019/11/object_onto#> .
@prefix rs: <https://w3id.org/rsk/onto#> .
"""
# Every construct G_e must show, in a few lines.
SMALL = PREFIXES + """
ex:Container a owl:Class ; rdfs:label "container"@en .
ex:Cup a owl:Class ; rdfs:subClassOf ex:Container .
ex:Handle a owl:Class .
ex:Mug a owl:Class ; rdfs:subClassOf ex:Container ,
    [ a owl:Restriction ; owl:onProperty ex:hasPart ; owl:qualifiedCardinality "1"^^xsd:nonNegativeInteger ;
      owl:onClass ex:Handle ] ;
    owl:disjointWith ex:Cup .
ex:BigMug a owl:Class ; skos:altLabel "big_mug" ; rdfs:subClassOf ex:Mug ,
    [ a owl:Restriction ; owl:onProperty ex:canHold ;
      owl:allValuesFrom [ a owl:Class ; owl:unionOf ( ex:Water ex:Milk ) ] ] ,
    [ a owl:Restriction ; owl:onProperty ex:hasMaterial ; owl:hasValue ex:ceramic ] ,
    [ a owl:Restriction ; owl:onProperty ex:hasPart ; owl:minCardinality "2"^^xsd:nonNegativeInteger ] .
ex:HotMug a owl:Class ; owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( ex:BigMug
    [ a owl:Restriction ; owl:onProperty ex:hasTemperature ; owl:someValuesFrom ex:Hot ] ) ] .
ex:Water a owl:Class . ex:Milk a owl:Class . ex:Oil a owl:Class . ex:Hot a owl:Class .
[] a owl:AllDisjointClasses ; owl:members ( ex:Water ex:Milk ex:Oil ) .
ex:hasPart a owl:ObjectProperty . ex:canHold a owl:ObjectProperty ; rdfs:label "can hold"@en .
ex:hasMaterial a owl:ObjectProperty . ex:hasTemperature a owl:ObjectProperty .
ex:ceramic a owl:NamedIndividual . ex:mug1 a owl:NamedIndividual , ex:BigMug .
"""


@pytest.fixture(scope="module")
def small() -> Graph:
    return Graph().parse(data=SMALL, format="turtle")


def edges(graph: nx.MultiDiGraph) -> set[tuple]:
    """(source, label, quantifier, cardinality, operator, target) with nodes by their label."""
    name = nx.get_node_attributes(graph, "label")
    return {(name[s], d["label"], d["quantifier"], d["cardinality"], d["operator"], name[t])
            for s, t, d in graph.edges(data=True)}


def expected(turtle: str) -> Graph:
    return Graph().parse(data=PREFIXES + turtle, format="turtle")


BIGMUG_EDGES_DEPTH_1 = {
    ("BigMug", "subClassOf", None, None, None, "Mug"),
    ("BigMug", "canHold", "only", None, None, "(Water or Milk)"),
    ("(Water or Milk)", "unionOf", None, None, None, "Water"),
    ("(Water or Milk)", "unionOf", None, None, None, "Milk"),
    ("BigMug", "hasMaterial", "value", None, None, "ceramic"),
    ("BigMug", "hasPart", "min", 2, None, "Thing"),
    ("HotMug", "equivalentClass", None, None, "intersection", "BigMug"),
}
BIGMUG_EDGES_UP = {
    ("Mug", "subClassOf", None, None, None, "Container"),
    ("Mug", "hasPart", "exactly", 1, None, "Handle"),
    ("Mug", "disjointWith", None, None, None, "Cup"),
}


def test_every_construct_on_a_small_ontology(small):
    assert edges(entity_graph(EX.BigMug, small, depth=1)) == BIGMUG_EDGES_DEPTH_1
    assert edges(entity_graph(EX.BigMug, small)) == BIGMUG_EDGES_DEPTH_1 | BIGMUG_EDGES_UP
    with_individuals = edges(entity_graph(EX.BigMug, small, depth=1, individuals=True))
    assert with_individuals - BIGMUG_EDGES_DEPTH_1 == {("mug1", "type", None, None, None, "BigMug")}


def test_all_disjoint_classes_and_definitions(small):
    assert edges(entity_graph(EX.Milk, small)) == {
        ("Milk", "disjointWith", None, None, None, "Water"),
        ("Milk", "disjointWith", None, None, None, "Oil")}
    assert edges(entity_graph(EX.HotMug, small, depth=1)) == {
        ("HotMug", "equivalentClass", None, None, "intersection", "BigMug"),
        ("HotMug", "hasTemperature", "some", None, "intersection", "Hot")}
    # the named part of a definition is a parent: the recursion goes on through BigMug
    assert BIGMUG_EDGES_UP <= edges(entity_graph(EX.HotMug, small))


def test_rdf_of_g_e_is_the_ontology_axioms(small):
    got = entity_rdf(EX.BigMug, small, depth=1)
    assert isomorphic(got, expected("""
        ex:BigMug a owl:Class ; skos:altLabel "big_mug" ; rdfs:subClassOf ex:Mug ,
            [ a owl:Restriction ; owl:onProperty ex:canHold ;
              owl:allValuesFrom [ a owl:Class ; owl:unionOf ( ex:Water ex:Milk ) ] ] ,
            [ a owl:Restriction ; owl:onProperty ex:hasMaterial ; owl:hasValue ex:ceramic ] ,
            [ a owl:Restriction ; owl:onProperty ex:hasPart ; owl:minCardinality "2"^^xsd:nonNegativeInteger ] .
        ex:HotMug a owl:Class ; owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( ex:BigMug
            [ a owl:Restriction ; owl:onProperty ex:hasTemperature ; owl:someValuesFrom ex:Hot ] ) ] .
        ex:Mug a owl:Class . ex:Water a owl:Class . ex:Milk a owl:Class . ex:Hot a owl:Class .
        ex:ceramic a owl:NamedIndividual .
        ex:hasPart a owl:ObjectProperty . ex:canHold a owl:ObjectProperty ; rdfs:label "can hold"@en .
        ex:hasMaterial a owl:ObjectProperty . ex:hasTemperature a owl:ObjectProperty .
    """))


def test_authors_centric_mug_one_hop(authors_owl):
    onto = load_graph(authors_owl)
    graph = entity_graph(AUTHORS.CentricMug, onto, depth=1)
    assert edges(graph) == {
        ("CentricMug", "subClassOf", None, None, None, "Mug"),
        ("CentricMug", "equivalentClass", None, None, "intersection", "Mug"),
        ("CentricMug", "hasMaterial", "some", None, "intersection", "Centric"),
        ("CentricMug", "isGraspableBy", "some", None, None, "HumanHand"),
        ("CentricMug", "isGraspableBy", "some", None, None, "KinovaArm"),
        ("CentricMug", "isGraspableBy", "some", None, None, "WAMArm"),
        ("CentricMug", "disjointWith", None, None, None, "GlassMug")}
    assert isomorphic(entity_rdf(AUTHORS.CentricMug, onto, depth=1), expected("""
        a:CentricMug a owl:Class ; rdfs:subClassOf a:Mug ,
            [ a owl:Restriction ; owl:onProperty a:isGraspableBy ; owl:someValuesFrom a:HumanHand ] ,
            [ a owl:Restriction ; owl:onProperty a:isGraspableBy ; owl:someValuesFrom a:KinovaArm ] ,
            [ a owl:Restriction ; owl:onProperty a:isGraspableBy ; owl:someValuesFrom a:WAMArm ] ;
          owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( a:Mug
            [ a owl:Restriction ; owl:onProperty a:hasMaterial ; owl:someValuesFrom a:Centric ] ) ] ;
          owl:disjointWith a:GlassMug .
        a:Mug a owl:Class . a:Centric a owl:Class . a:HumanHand a owl:Class . a:KinovaArm a owl:Class .
        a:WAMArm a owl:Class . a:GlassMug a owl:Class .
        a:isGraspableBy a owl:ObjectProperty . a:hasMaterial a owl:ObjectProperty .
    """))


def test_authors_hot_water_and_water(authors_owl):
    onto = load_graph(authors_owl)
    hot_water = """
        a:HotWater a owl:Class ; rdfs:subClassOf a:Water ; owl:equivalentClass [ a owl:Class ;
            owl:intersectionOf ( a:Water [ a owl:Restriction ; owl:onProperty a:hasGenericTemperature ;
                                            owl:someValuesFrom a:Hot ] ) ] .
        a:Water a owl:Class . a:Hot a owl:Class . a:hasGenericTemperature a owl:ObjectProperty .
        a:ColdWater a owl:Class ; owl:disjointWith a:HotWater .   # told on ColdWater, shown on both
    """
    assert isomorphic(entity_rdf(AUTHORS.HotWater, onto, depth=1), expected(hot_water))
    assert edges(entity_graph(AUTHORS.Water, onto, depth=1)) == {
        ("Water", "subClassOf", None, None, None, "FluidFood"),
        ("Water", "equivalentClass", None, None, "union", "ColdWater"),
        ("Water", "equivalentClass", None, None, "union", "HotWater"),
        *{("Water", "disjointWith", None, None, None, other)
          for other in ("Beverage", "Cereal", "Milk", "Oil", "Rice")},
        ("ColdWater", "subClassOf", None, None, None, "Water"),
        ("HotWater", "subClassOf", None, None, None, "Water"),
        ("ColdWater", "equivalentClass", None, None, "intersection", "Water"),
        ("HotWater", "equivalentClass", None, None, "intersection", "Water")}


def test_every_authors_class_has_at_least_the_one_hop_search(authors_owl):
    """Parents, subclasses, equivalent-class parts and restrictions, as owlready2 reads them."""
    import owlready2

    onto = load_graph(authors_owl)
    world = owlready2.World()
    reference = world.get_ontology(authors_owl.as_uri()).load()
    classes = list(reference.classes())
    assert len(classes) == 65
    quantifier = {owlready2.SOME: "some", owlready2.ONLY: "only", owlready2.VALUE: "value",
                  owlready2.MIN: "min", owlready2.MAX: "max", owlready2.EXACTLY: "exactly"}

    def named(value) -> str:
        if isinstance(value, (owlready2.Or, owlready2.And)):
            word = " or " if isinstance(value, owlready2.Or) else " and "
            return "(" + word.join(named(c) for c in value.Classes) + ")"
        return value.name

    def one_hop(cls) -> set[tuple]:
        found = set()
        for sup in cls.is_a:
            if isinstance(sup, owlready2.ThingClass) and sup is not owlready2.Thing:
                found.add(("subClassOf", sup.name, None))
            elif isinstance(sup, owlready2.Restriction):
                found.add((sup.property.name, named(sup.value), quantifier[sup.type]))
        for sub in cls.subclasses():
            found.add(("sub", sub.name, None))
        for eq in cls.equivalent_to:
            for part in getattr(eq, "Classes", [eq]):
                if isinstance(part, owlready2.ThingClass):
                    found.add(("equivalentClass", part.name, None))
                elif isinstance(part, owlready2.Restriction):
                    found.add((part.property.name, named(part.value), quantifier[part.type]))
        return found

    for cls in classes:
        graph = entity_graph(URIRef(cls.iri), onto, depth=1)
        name = nx.get_node_attributes(graph, "label")
        ours = {(d["label"], name[t], d["quantifier"]) for s, t, d in graph.edges(data=True)
                if s == URIRef(cls.iri)}
        ours |= {("sub", name[s], None) for s, t, d in graph.edges(data=True)
                 if t == URIRef(cls.iri) and d["kind"] == "subClassOf"}
        assert one_hop(cls) <= ours, cls.name
    world.close()


@pytest.mark.parametrize("term, turtle", [
    (RS.CentricMug, """
        rs:CentricMug a owl:Class ; rdfs:label "centric mug"@en ; skos:altLabel "centric_mug" ;
            rdfs:subClassOf rs:Mug ,
                [ a owl:Restriction ; owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:HumanHand ] ,
                [ a owl:Restriction ; owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:KinovaArm ] ,
                [ a owl:Restriction ; owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:WAMArm ] ,
                [ a owl:Restriction ; owl:onProperty rs:canHold ; owl:someValuesFrom rs:HotWater ] ;
            owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( rs:Mug
                [ a owl:Restriction ; owl:onProperty rs:hasMaterial ; owl:someValuesFrom rs:Centric ] ) ] .
    """),
    (RS.ColdWater, """
        rs:ColdWater a owl:Class ; rdfs:label "cold water"@en ; skos:altLabel "cold_water" ;
            rdfs:subClassOf rs:Water ;
            owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( rs:Water
                [ a owl:Restriction ; owl:onProperty rs:hasTemperature ; owl:someValuesFrom rs:Cold ] ) ] .
    """),
])
def test_bundled_g_e_axioms_of_the_entity(term, turtle):
    """The entity's own axioms in G_e, hand-written from the contract's modelling (neighbours' labels aside)."""
    got = entity_rdf(term, depth=1)
    own = Graph()
    for triple in got:
        if triple[0] == term or not isinstance(triple[0], URIRef):
            own.add(triple)
    want = expected(turtle)
    # disjointness of the bundled file is free to grow: compare it apart
    for triple in list(own.triples((term, OWL.disjointWith, None))):
        own.remove(triple)
    for triple in list(own):
        if triple[1] == OWL.members or (triple[1] == RDF.type and triple[2] == OWL.AllDisjointClasses):
            own.remove(triple)
    own = _drop_dangling(own)
    assert isomorphic(own, want), own.serialize(format="turtle")


def _drop_dangling(graph: Graph) -> Graph:
    """Remove blank-node structures no longer reachable from a named subject."""
    from rdflib import BNode

    reachable, stack = set(), [o for s, p, o in graph if isinstance(s, URIRef) and isinstance(o, BNode)]
    while stack:
        node = stack.pop()
        if node in reachable:
            continue
        reachable.add(node)
        stack.extend(o for o in graph.objects(node) if isinstance(o, BNode))
    out = Graph()
    for s, p, o in graph:
        if isinstance(s, URIRef) or s in reachable:
            out.add((s, p, o))
    return out


def test_bundled_g_e_taxonomy_reaches_the_root():
    graph = entity_graph(RS.CentricMug)
    chain = [RS.CentricMug, RS.Mug, RS.Container, RS.PhysicalObject, RS.PhysicalThing]
    for child, parent in zip(chain, chain[1:]):
        assert any(d["kind"] == "subClassOf" for d in graph.get_edge_data(child, parent).values())
    assert not any(d["inferred"] for _, _, d in graph.edges(data=True))


def test_depth_limits_the_climb():
    one = entity_graph(RS.CentricMug, depth=1)
    two = entity_graph(RS.CentricMug, depth=2)
    full = entity_graph(RS.CentricMug)
    assert RS.Container not in one and RS.Container in two and RS.PhysicalThing in full
    assert set(one.edges) < set(two.edges) < set(full.edges)
    with pytest.raises(UsageError):
        entity_graph(RS.CentricMug, depth=0)


def test_graph_is_cached_frozen_and_rdf_is_fresh():
    first = entity_graph(RS.GlassCup)
    assert entity_graph(RS.GlassCup) is first and nx.is_frozen(first)
    rdf = entity_rdf(RS.GlassCup)
    rdf.remove((None, None, None))
    assert len(entity_rdf(RS.GlassCup)) == len(entity_triples(RS.GlassCup)) > 0


def test_warm_lookup_is_under_a_millisecond_per_class():
    onto = load_graph(None)
    classes = [c for c in onto.subjects(RDF.type, OWL.Class) if isinstance(c, URIRef)]
    for cls in classes:
        entity_graph(cls, onto)
    start = time.perf_counter()
    for cls in classes:
        entity_graph(cls, onto)
    assert (time.perf_counter() - start) / len(classes) < 1e-3


def test_unknown_term_and_resolution():
    with pytest.raises(UnknownEntityError, match="not a term of this ontology"):
        entity_graph(URIRef("http://example.org/FlyingSaucer"))
    with pytest.raises(UnknownEntityError, match="unknown entity 'flying_saucer'"):
        resolve_entity("flying_saucer")
    link = resolve_entity("centric_mugg")
    assert link.term == RS.CentricMug and link.method == "close"


def test_renderings(small):
    graph = entity_graph(EX.BigMug, small, depth=1)
    dot = entity_dot(graph)
    assert dot.startswith("digraph") and 'label="canHold only"' in dot and 'label="hasPart min 2"' in dot
    data = entity_json(graph)
    assert data["entity"] == str(EX.BigMug) and len(data["edges"]) == len(BIGMUG_EDGES_DEPTH_1)
    text = entity_text(graph)
    assert text.splitlines()[0].startswith("BigMug")


@pytest.mark.java
@pytest.mark.slow
def test_inferred_superclasses_are_marked(small, tmp_path):
    # D is told to be a BigMug with a hot temperature, so HermiT classifies it under HotMug.
    onto = Graph().parse(data=SMALL + """
        ex:D a owl:Class ; rdfs:subClassOf ex:BigMug ,
            [ a owl:Restriction ; owl:onProperty ex:hasTemperature ; owl:someValuesFrom ex:Hot ] .
    """, format="turtle")
    told = entity_graph(EX.D, onto, depth=1)
    assert EX.HotMug not in told
    graph = entity_graph(EX.D, onto, depth=1, inferred=True)
    inferred = [(s, t) for s, t, d in graph.edges(data=True) if d["inferred"]]
    assert inferred == [(EX.D, EX.HotMug)]
    assert (EX.D, URIRef("http://www.w3.org/2000/01/rdf-schema#subClassOf"), EX.HotMug) in \
        entity_triples(EX.D, onto, depth=1, inferred=True)


def test_load_errors(tmp_path):
    bad = tmp_path / "bad.owl"
    bad.write_text('<?xml version="1.0"?>\n<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">\n<oops>\n</rdf:RDF>\n')
    with pytest.raises(OntologyLoadError, match=r"bad.owl:\d+: not a well-formed"):
        load_graph(bad)
    with pytest.raises(OntologyLoadError, match="cannot read ontology"):
        load_graph(tmp_path / "missing.owl")
    good = tmp_path / "good.ttl"
    good.write_text(SMALL)
    assert load_graph(good) is load_graph(good)
