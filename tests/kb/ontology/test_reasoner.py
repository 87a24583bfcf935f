"""HermiT over the ontology: consistency, the commonsense axioms checked by reasoning, errors, cache.

Each ABox case is the bundled ontology plus a few inline Turtle triples, written as RDF/XML.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from rdflib import Graph

from rsk.errors import OntologyLoadError, ReasonerError
from rsk.kb import resources
from rsk.kb.ontology.terms import RS
from rsk.kb.ontology.reasoner import check
from rsk.kb.rdf import local_name

PREFIXES = "@prefix rs: <https://w3id.org/rsk/onto#> . @prefix owl: <http://www.w3.org/2002/07/owl#> .\n"


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))


def with_abox(tmp_path: Path, turtle: str, name: str = "case.owl") -> Path:
    graph = Graph()
    with resources.ontology_file() as path:
        graph.parse(path, format="xml")
    graph.parse(data=PREFIXES + turtle, format="turtle")
    out = tmp_path / name
    graph.serialize(out, format="xml")
    return out


@pytest.fixture(scope="module")
def bundled_report():
    return check(use_cache=False)


@pytest.mark.java
def test_bundled_ontology_is_consistent_and_coherent(bundled_report):
    assert bundled_report.consistent and bundled_report.unsatisfiable == () and bundled_report.ok
    assert not bundled_report.cached
    assert bundled_report.classes >= 65


@pytest.mark.java
@pytest.mark.parametrize("sub, sup", [
    (RS.HotWater, RS.HotSubstance),          # defined class: Water ⊓ ∃hasTemperature.Hot
    (RS.HotMilk, RS.HotSubstance),
    (RS.GlassCup, RS.WAMGraspable),          # which manipulator can grasp what
    (RS.PaperCup, RS.KinovaGraspable),
    (RS.OilBottle, RS.HumanGraspable),
    (RS.FluidFood, RS.Pourable),
    (RS.RiceBag, RS.PlasticBag),             # a bag of thin plastic (so graspable by a hand through it)
    (RS.BeerGlass, RS.GlassCup),             # a cup made of glass
    (RS.Goblet, RS.GlassCup),
    (RS.CerealBox, RS.Carton),               # a paper box
    (RS.PastaBox, RS.Carton),
    (RS.Ladle, RS.Container),                # it can hold a liquid (canHold's domain)
])
def test_expected_inferred_subsumptions(bundled_report, sub, sup):
    assert (str(sub), str(sup)) in bundled_report.inferred


@pytest.mark.java
@pytest.mark.parametrize("sub, sup", [(RS.RiceBag, RS.WAMGraspable), (RS.PaperCup, RS.WAMGraspable),
                                      (RS.ColdWater, RS.HotSubstance), (RS.MilkCan, RS.Carton),
                                      (RS.Spatula, RS.Container), (RS.Teapot, RS.Pot)])
def test_no_unwarranted_subsumptions(bundled_report, sub, sup):
    assert (str(sub), str(sup)) not in bundled_report.inferred


@pytest.mark.java
def test_bridge_is_consistent_with_ours():
    with resources.ontology_file() as ours, resources.bridge_file() as bridge:
        report = check([ours, bridge])
    assert report.ok and len(report.inputs) == 2


@pytest.mark.java
@pytest.mark.slow
def test_paper_cup_with_burning_hot_water_is_inconsistent(tmp_path):
    case = with_abox(tmp_path, "rs:myCup a rs:PaperCup ; rs:contains rs:boiling . rs:boiling a rs:BurningHotWater .")
    report = check([case])
    assert not report.consistent and not report.ok
    assert set(report.culprits) == {"myCup", "boiling"}
    assert any("PaperCup" in axiom for axiom in report.explanation)
    assert any("Paper subClassOf canWithstandTemperature only" in axiom for axiom in report.explanation)


@pytest.mark.java
@pytest.mark.slow
@pytest.mark.parametrize("turtle, consistent", [
    # a glass cup can hold hot water, and (kettle glass) burning-hot water
    ("rs:c a rs:GlassCup ; rs:contains rs:w . rs:w a rs:HotWater .", True),
    ("rs:c a rs:GlassCup ; rs:contains rs:w . rs:w a rs:Water ; rs:hasTemperature rs:t . rs:t a rs:BurningHot .", True),
    # a paper cup holds hot, not burning-hot contents: the temperature given as a value this time
    ("rs:c a rs:PaperCup ; rs:contains rs:w . rs:w a rs:HotWater .", True),
    ("rs:c a rs:PaperCup ; rs:contains rs:w . rs:w a rs:Water ; rs:hasTemperature rs:t . rs:t a rs:BurningHot .", False),
    # soft plastic withstands cold contents only
    ("rs:b a rs:PlasticBottle ; rs:contains rs:w . rs:w a rs:HotWater .", False),
    # plastic and hard bottles are disjoint
    ("rs:b a rs:PlasticBottle, rs:HardBottle .", False),
    # a pour's source is a container holding something pourable
    ("rs:e a rs:Pouring ; rs:hasAgent rs:wam1 ; rs:hasPatient rs:w ; rs:hasSource rs:glassCup1 . rs:w a rs:ColdWater .", True),
    ("rs:e a rs:Pouring ; rs:hasSource rs:wam1 .", False),
    ("rs:e a rs:Pouring ; rs:hasSource rs:glassCup1 . rs:glassCup1 a [ a owl:Restriction ; owl:onProperty rs:contains ; owl:allValuesFrom [ a owl:Class ; "
     "owl:complementOf rs:Pourable ] ] .", False),
    # the patient of an empty move is nothing, and nothing is not a physical thing
    ("rs:e a rs:EmptyMoving ; rs:hasPatient rs:glassCup1 .", False),
])
def test_commonsense_axioms_by_reasoning(tmp_path, turtle, consistent):
    assert check([with_abox(tmp_path, turtle)], explain=False).consistent is consistent


@pytest.mark.java
@pytest.mark.slow
def test_unsatisfiable_class_is_named(tmp_path):
    case = with_abox(tmp_path, """
        rs:ScaldedPaperCup a owl:Class ;
            owl:equivalentClass [ a owl:Class ; owl:intersectionOf ( rs:PaperCup
                [ a owl:Restriction ; owl:onProperty rs:canHold ; owl:someValuesFrom rs:BurningHotWater ] ) ] .""")
    report = check([case])
    assert report.consistent and not report.ok
    assert [local_name(c) for c in report.unsatisfiable] == ["ScaldedPaperCup"]


@pytest.mark.java
def test_authors_ontology_loads_and_reasons(authors_owl):
    report = check([authors_owl])
    assert report.consistent and report.unsatisfiable == ()
    assert report.classes == 65


@pytest.mark.java
@pytest.mark.slow
def test_repeat_run_is_cached_and_does_not_start_java(tmp_path, monkeypatch):
    case = with_abox(tmp_path, "rs:c a rs:GlassCup .")
    first = check([case])
    monkeypatch.setenv("RSK_JAVA", str(tmp_path / "no-java-here"))
    second = check([case])  # would raise ReasonerError if it tried to start Java
    assert second.cached and not first.cached
    assert (second.consistent, second.inferred) == (first.consistent, first.inferred)
    case.write_text(case.read_text().replace("GlassCup", "PaperCup"))
    with pytest.raises(ReasonerError, match="apt-get install -y default-jre-headless"):
        check([case])  # new content, new key: needs Java again


@pytest.mark.java
def test_timeout_is_a_reasoner_error(tmp_path):
    with pytest.raises(ReasonerError, match="time-out"):
        check([with_abox(tmp_path, "rs:c a rs:GlassCup .")], timeout=0.05)


def test_missing_file_is_a_load_error(tmp_path):
    with pytest.raises(OntologyLoadError, match="no such file"):
        check([tmp_path / "absent.owl"])


def test_syntax_error_names_the_line(tmp_path):
    with resources.ontology_file() as path:
        lines = path.read_text().splitlines()
    lines[11] = lines[11] + " <broken"
    bad = tmp_path / "bad.owl"
    bad.write_text("\n".join(lines))
    with pytest.raises(OntologyLoadError, match=r"bad\.owl:1[23]:\d+: not well-formed RDF/XML"):
        check([bad])


def test_unresolvable_import_is_a_load_error(tmp_path):
    onto = tmp_path / "imports.owl"
    onto.write_text("""<?xml version="1.0"?>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:owl="http://www.w3.org/2002/07/owl#">
  <owl:Ontology rdf:about="http://example.org/a">
    <owl:imports rdf:resource="http://example.org/not-reachable-offline"/>
  </owl:Ontology>
</rdf:RDF>""")
    with pytest.raises(OntologyLoadError, match="cannot be resolved offline"):
        check([onto])


@pytest.mark.java
@pytest.mark.slow
def test_import_of_our_iri_resolves_to_the_bundled_file(tmp_path):
    onto = tmp_path / "extends.owl"
    onto.write_text(f"""<?xml version="1.0"?>
<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:owl="http://www.w3.org/2002/07/owl#"
         xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#">
  <owl:Ontology rdf:about="http://example.org/lab">
    <owl:imports rdf:resource="{resources.ONTOLOGY_IRI}"/>
  </owl:Ontology>
  <owl:Class rdf:about="http://example.org/lab#TeaCup">
    <rdfs:subClassOf rdf:resource="{RS.GlassCup}"/>
  </owl:Class>
</rdf:RDF>""")
    report = check([onto])
    assert report.ok
    assert report.classes >= 66  # the imported ontology's classes came along
    assert ("http://example.org/lab#TeaCup", str(RS.GlassCup)) not in report.inferred  # told, not inferred


def test_turtle_syntax_error_names_the_line(tmp_path):
    bad = tmp_path / "bad.ttl"
    bad.write_text("@prefix owl: <http://www.w3.org/2002/07/owl#> .\n<urn:x> a owl:Ontology ;; broken\n")
    with pytest.raises(OntologyLoadError, match=r"bad\.ttl:2: expected"):
        check([bad])


@pytest.mark.java
def test_turtle_input_goes_through_rdflib(tmp_path):
    ttl = tmp_path / "small.ttl"
    ttl.write_text(PREFIXES + "<http://example.org/s> a owl:Ontology . rs:A a owl:Class . rs:B a owl:Class ; "
                   "<http://www.w3.org/2000/01/rdf-schema#subClassOf> rs:A .")
    report = check([ttl])
    assert report.ok and report.classes == 2 and report.inferred == ()


@pytest.mark.java
def test_foreign_datatype_does_not_stop_hermit(tmp_path):
    ttl = tmp_path / "datatype.ttl"
    ttl.write_text(PREFIXES + "<http://example.org/d> a owl:Ontology . rs:p a owl:DatatypeProperty ; "
                   "<http://www.w3.org/2000/01/rdf-schema#range> rs:myType . rs:i a owl:NamedIndividual ; "
                   'rs:p "x"^^rs:myType .')
    assert check([ttl]).consistent
