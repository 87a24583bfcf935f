"""The ontology lint (rsk report) and the counts and OWL 2 profile check (rsk stats), on inline Turtle."""
from __future__ import annotations

import pytest
from rdflib import Graph

from rsk.kb import resources
from rsk.kb.ontology.lint import CHECKS, Severity, lint
from rsk.kb.ontology.knowledge import load_graph
from rsk.kb.ontology.stats import ontology_stats

HEAD = """@prefix owl: <http://www.w3.org/2002/07/owl#> . @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix dcterms: <http://purl.org/dc/terms/> . @prefix xsd: <http://www.w3.org/2001/XMLSchema#> .
@prefix ex: <http://example.org/x#> .
"""
META = """<http://example.org/x> a owl:Ontology ; dcterms:title "x" ; dcterms:description "d" ;
    dcterms:license <http://example.org/licence> ; owl:versionIRI <http://example.org/x/1> .
"""


def graph(turtle: str, meta: bool = True) -> Graph:
    return Graph().parse(data=HEAD + (META if meta else "") + turtle, format="turtle")


def found(turtle: str, meta: bool = True) -> set[tuple[str, str]]:
    return {(p.check, p.subject.split("#")[-1]) for p in lint(graph(turtle, meta)).problems}


def test_bundled_ontology_and_bridge_have_no_errors_or_warnings():
    with resources.bridge_file() as bridge:
        for onto in (load_graph(), load_graph(bridge)):
            report = lint(onto)
            assert report.at_or_above("warn") == (), report.at_or_above("warn")[:3]
            assert report.entities > 40


def test_missing_labels_comments_and_parents():
    problems = found("""
        ex:Top a owl:Class ; rdfs:label "top" ; rdfs:comment "the top class" .
        ex:Child a owl:Class ; rdfs:subClassOf ex:Top .
        ex:Defined a owl:Class ; rdfs:label "defined" ; rdfs:comment "a defined class" ;
            owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( ex:Top [ a owl:Restriction ;
                owl:onProperty ex:p ; owl:someValuesFrom ex:Top ] ) ] .
        ex:p a owl:ObjectProperty ; rdfs:label "p" ; rdfs:comment "a property" .
    """)
    assert ("missing_label", "Child") in problems and ("missing_comment", "Child") in problems
    assert ("missing_superclass", "Top") in problems
    assert ("missing_superclass", "Defined") not in problems  # a named part of its definition is a parent
    assert ("missing_superclass", "Child") not in problems
    assert {("missing_domain", "p"), ("missing_range", "p")} <= problems


def test_duplicate_and_multiple_labels_and_whitespace():
    problems = found("""
        ex:A a owl:Class ; rdfs:label "Cup"@en ; rdfs:comment "a" ; rdfs:subClassOf ex:C .
        ex:B a owl:Class ; rdfs:label "cup"@en ; rdfs:comment "b" ; rdfs:subClassOf ex:C .
        ex:C a owl:Class ; rdfs:label "c"@en, "see"@en ; rdfs:comment "c" .
        ex:D a owl:Class ; rdfs:label " d"@en ; rdfs:comment "d" ; rdfs:subClassOf ex:C .
    """)
    assert {("duplicate_label", "A"), ("duplicate_label", "B")} <= problems
    assert ("multiple_labels", "C") in problems and ("label_whitespace", "D") in problems


def test_domain_inherited_from_super_or_inverse_property_counts():
    problems = found("""
        ex:C a owl:Class ; rdfs:label "c" ; rdfs:comment "c" .
        ex:top a owl:ObjectProperty ; rdfs:label "top" ; rdfs:comment "t" ; rdfs:domain ex:C ; rdfs:range ex:C .
        ex:sub a owl:ObjectProperty ; rdfs:label "sub" ; rdfs:comment "s" ; rdfs:subPropertyOf ex:top .
        ex:inv a owl:ObjectProperty ; rdfs:label "inv" ; rdfs:comment "i" ; owl:inverseOf ex:top .
    """)
    assert not {p for p in problems if p[0] in ("missing_domain", "missing_range")}


def test_ontology_metadata_and_untyped_individual():
    problems = found("""
        <http://example.org/y> a owl:Ontology .
        ex:i a owl:NamedIndividual ; rdfs:label "i" .
    """, meta=False)
    assert {c for c, _ in problems} >= {"missing_ontology_title", "missing_ontology_description",
                                        "missing_ontology_license", "missing_version_iri",
                                        "individual_without_type"}
    assert found("ex:A a owl:Class .", meta=False) >= {("missing_ontology_declaration", "")}


def test_severities_and_fail_levels():
    report = lint(graph('ex:A a owl:Class ; rdfs:label "a" .'))
    assert [p.check for p in report.problems] == ["missing_comment", "missing_superclass"]
    assert report.fails("warn") and not report.fails("error")
    assert CHECKS["missing_label"][0] is Severity.error and CHECKS["missing_superclass"][0] is Severity.info


def test_stats_counts_restrictions_and_axioms():
    s = ontology_stats(graph("""
        ex:A a owl:Class . ex:B a owl:Class . ex:C a owl:Class .
        ex:p a owl:ObjectProperty . ex:d a owl:DatatypeProperty ; rdfs:range xsd:integer .
        ex:A rdfs:subClassOf ex:B, [ a owl:Restriction ; owl:onProperty ex:p ; owl:someValuesFrom ex:C ],
            [ a owl:Restriction ; owl:onProperty ex:p ; owl:allValuesFrom ex:C ] .
        ex:B owl:disjointWith ex:C .
        ex:a a owl:NamedIndividual, ex:A ; ex:p ex:b ; ex:d 3 . ex:b a ex:C .
    """))
    assert (s.classes, s.object_properties, s.data_properties, s.individuals) == (3, 1, 1, 2)
    assert s.restrictions == {"only": 1, "some": 1}
    assert s.axioms["SubClassOf"] == 3 and s.axioms["DisjointClasses"] == 1
    assert s.axioms["ClassAssertion"] == 2 and s.axioms["ObjectPropertyAssertion"] == 1
    assert s.axioms["DataPropertyAssertion"] == 1


@pytest.mark.parametrize("axioms, profile", [
    # plain taxonomy with existentials: OWL 2 EL
    ("ex:A rdfs:subClassOf ex:B, [ a owl:Restriction ; owl:onProperty ex:p ; owl:someValuesFrom ex:B ] .", "EL"),
    # an inverse property rules EL out; existential with owl:Thing on the left is QL
    ("ex:q owl:inverseOf ex:p . [ a owl:Restriction ; owl:onProperty ex:p ; owl:someValuesFrom owl:Thing ] "
     "rdfs:subClassOf ex:A .", "QL"),
    # universal on the right, union on the left: OWL 2 RL
    ("ex:A rdfs:subClassOf [ a owl:Restriction ; owl:onProperty ex:p ; owl:allValuesFrom ex:B ] . "
     "[ a owl:Class ; owl:unionOf ( ex:A ex:B ) ] rdfs:subClassOf ex:B .", "RL"),
    # union on the right and existential on the right: only DL
    ("ex:A owl:equivalentClass [ a owl:Class ; owl:unionOf ( ex:B [ a owl:Restriction ; owl:onProperty ex:p ; "
     "owl:allValuesFrom ex:B ] ) ] . ex:B rdfs:subClassOf [ a owl:Restriction ; owl:onProperty ex:p ; "
     "owl:someValuesFrom ex:A ] .", "DL"),
    # an undeclared class breaks OWL 2 DL's typing rules: Full
    ("ex:A rdfs:subClassOf ex:Undeclared .", "Full"),
    # a cardinality restriction on a transitive property is outside DL
    ("ex:p a owl:TransitiveProperty . ex:A rdfs:subClassOf [ a owl:Restriction ; owl:onProperty ex:p ; "
     "owl:maxCardinality 1 ] .", "Full"),
])
def test_profile_check(axioms, profile):
    g = graph("ex:A a owl:Class . ex:B a owl:Class . ex:p a owl:ObjectProperty . ex:q a owl:ObjectProperty .\n" + axioms)
    s = ontology_stats(g)
    assert s.profile == profile, s.profiles
    assert s.profile in s.within or profile == "Full"


def test_bundled_ontology_is_dl_not_a_smaller_profile():
    s = ontology_stats(load_graph())
    assert s.profile == "DL"
    assert "allValuesFrom" in s.profiles["EL"] and "someValuesFrom in a superclass" in s.profiles["RL"]
