"""What the bundled ontology must contain: counts, metadata, labels, the vocabulary, the contract terms.

No reasoner here (see test_reasoner.py): these read the RDF with rdflib only.
"""
from __future__ import annotations

import importlib.util
import re

import pytest
from rdflib import OWL, RDF, RDFS, SKOS, BNode, Graph, Literal, URIRef
from rdflib.namespace import DCTERMS

from rsk.kb import resources
from rsk.kb.ontology.terms import RS
from rsk.kb.ontology.stats import ontology_stats

from ...conftest import ROOT, VOCABULARY


# names of docs/CONTRACT.md that other modules code against
CONTRACT_CLASSES = """Beverage BlenderCup CentricBowl CentricMug CerealBox Cereal ColdMilk ColdOil ColdWater
GlassCup GlassMug GlassWaterKettle HardBottle HardWaterKettle HotMilk HotWater IronPan IronPot MilkCan
OilBottle PaperCup Pasta PastaBox PlasticBottle Rice RiceBag Water Milk Oil BurningHotWater HotOil
PlasticCup Cup Mug Bowl Bottle WaterKettle Pot Pan Box Bag Can Container Food FluidFood GranularFood
Substance PhysicalObject PhysicalThing HumanHand WAMArm KinovaArm Manipulator Action Event Grasping
Releasing Pouring Holding Moving EmptyMoving Pointing Intending NoAction Empty MaterialPartition
Centric Glass Hard Iron Paper Plastic ThinPlastic TemperatureValuePartition BurningHot Cold Hot
Context PourContext StaticContext Run Clip Model""".split()
CONTRACT_OBJECT_PROPERTIES = """hasAgent hasPatient hasSource hasDestination hasInstrument grasps holds
pours moves releases pointsAt intends pouredFrom pouredInto contains canHold hasMaterial hasTemperature
canWithstandTemperature canGrasp isGraspableBy canPour observedIn inRun""".split()
CONTRACT_DATA_PROPERTIES = """clipIndex startFrame endFrame startSeconds endSeconds fps captionText
confidence tokenProbabilities linkScore attentionFile""".split()


@pytest.fixture(scope="module")
def onto() -> Graph:
    with resources.ontology_file() as path:
        return Graph().parse(path, format="xml")


def rs_terms(graph: Graph, rdf_type) -> set[URIRef]:
    return {s for s in graph.subjects(RDF.type, rdf_type) if isinstance(s, URIRef) and s.startswith(str(RS))}


def told_ancestors(graph: Graph, term: URIRef) -> set[URIRef]:
    seen, todo = set(), [term]
    while todo:
        for parent in graph.objects(todo.pop(), RDFS.subClassOf):
            if isinstance(parent, URIRef) and parent not in seen:
                seen.add(parent)
                todo.append(parent)
    return seen


def test_at_least_the_papers_counts(onto):
    stats = ontology_stats(onto)
    assert len(rs_terms(onto, OWL.Class)) >= 65
    assert len(rs_terms(onto, OWL.NamedIndividual)) >= 30
    assert len(rs_terms(onto, OWL.ObjectProperty)) >= 14
    assert stats.profile == "DL"


def test_ontology_metadata(onto):
    iri = URIRef(resources.ONTOLOGY_IRI)
    assert (iri, RDF.type, OWL.Ontology) in onto
    for prop in (DCTERMS.title, DCTERMS.description, DCTERMS.license):
        assert onto.value(iri, prop) is not None, prop
    assert re.fullmatch(r"https://w3id\.org/rsk/onto/\d+\.\d+\.\d+", str(onto.value(iri, OWL.versionIRI)))


@pytest.mark.parametrize("rdf_type", [OWL.Class, OWL.ObjectProperty, OWL.DatatypeProperty, OWL.NamedIndividual])
def test_label_and_comment_on_every_entity(onto, rdf_type):
    terms = {s for s in onto.subjects(RDF.type, rdf_type) if isinstance(s, URIRef)}
    assert terms
    for term in terms:
        labels = list(onto.objects(term, RDFS.label))
        assert len(labels) == 1 and labels[0].language == "en", term
        assert any(isinstance(c, Literal) and len(c) > 10 for c in onto.objects(term, RDFS.comment)), term


def test_labels_are_unique(onto):
    labels = [str(o).lower() for s, o in onto.subject_objects(RDFS.label) if s != URIRef(resources.ONTOLOGY_IRI)]
    assert len(labels) == len(set(labels))


@pytest.mark.parametrize("token", sorted(VOCABULARY))
def test_one_term_per_vocabulary_word(onto, token):
    """Exactly one term carries the word as skos:altLabel (or as its label), and it is the expected one."""
    carriers = {s for p in (SKOS.altLabel, RDFS.label) for s, o in onto.subject_objects(p) if str(o) == token}
    assert carriers == {VOCABULARY[token]}
    assert (VOCABULARY[token], SKOS.altLabel, Literal(token)) in onto


def test_contract_terms_exist_with_their_kind(onto):
    assert {RS[n] for n in CONTRACT_CLASSES} <= rs_terms(onto, OWL.Class)
    assert {RS[n] for n in CONTRACT_OBJECT_PROPERTIES} <= rs_terms(onto, OWL.ObjectProperty)
    assert {RS[n] for n in CONTRACT_DATA_PROPERTIES} <= rs_terms(onto, OWL.DatatypeProperty)


def test_defined_namespace_matches_the_owl_file_both_ways(onto):
    in_file = {str(s)[len(str(RS)):] for s in onto.subjects() if isinstance(s, URIRef) and s.startswith(str(RS))}
    in_namespace = set(RS.__annotations__)
    assert in_file == in_namespace
    with pytest.raises(AttributeError):
        RS.NotATerm  # noqa: B018  (_fail=True)


def test_generator_reproduces_the_committed_file(onto):
    """tools/build_ontology.py is how the file was written; the two must not drift apart."""
    spec = importlib.util.spec_from_file_location("build_ontology", ROOT / "tools" / "build_ontology.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # builds the graphs; writes nothing unless run as a script
    assert tree_form(module.g) == tree_form(onto)
    bridge = Graph().parse(ROOT / "ontology" / "bridges" / "soma.owl", format="xml")
    assert tree_form(module.build_bridge()) == tree_form(bridge)


def tree_form(graph: Graph) -> set:
    """The graph with each blank node replaced by a hash of the tree below it.

    OWL's blank nodes (restrictions, lists, unions) form trees, so this is an exact comparison here
    and much faster than rdflib.compare.isomorphic's general canonicalisation."""
    memo: dict = {}

    def key(node):
        if not isinstance(node, BNode):
            return node
        if node not in memo:
            memo[node] = hash(tuple(sorted((str(p), str(key(o))) for p, o in graph.predicate_objects(node))))
        return memo[node]

    return {(key(s), p, key(o)) for s, p, o in graph if not isinstance(s, BNode) or
            not any(True for _ in graph.subjects(None, s))}


def test_taxonomy_fixes_the_authors_weak_spots(onto):
    for grain in (RS.Rice, RS.Cereal, RS.Pasta):
        assert RS.GranularFood in told_ancestors(onto, grain)
        assert RS.FluidFood not in told_ancestors(onto, grain)
    for fluid in (RS.Water, RS.Milk, RS.Oil, RS.Beverage):
        assert RS.FluidFood in told_ancestors(onto, fluid)
    assert (RS.FluidFood, OWL.disjointWith, RS.GranularFood) in onto
    assert (RS.oilBottle1, RDF.type, RS.OilBottle) in onto
    assert (RS.oilBottle1, RDF.type, RS.PlasticBottle) not in onto
    for temp in ("Cold", "Hot"):
        for base in ("Water", "Milk", "Oil"):
            assert RS[base] in told_ancestors(onto, RS[temp + base])


def test_actions_are_events_with_roles(onto):
    actions = [RS.Grasping, RS.Releasing, RS.Pouring, RS.Holding, RS.Moving, RS.EmptyMoving,
               RS.Pointing, RS.Intending, RS.NoAction]
    for action in actions:
        assert {RS.Action, RS.Event} <= told_ancestors(onto, action), action
    assert RS.Moving in told_ancestors(onto, RS.EmptyMoving)
    for role in (RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination, RS.hasInstrument):
        assert (role, RDFS.subPropertyOf, RS.hasParticipant) in onto
        assert onto.value(role, RDFS.domain) in (RS.Event, RS.Action)
    assert onto.value(RS.hasAgent, RDFS.range) == RS.Manipulator


@pytest.mark.parametrize("edge", ["grasps", "holds", "pours", "moves", "releases", "pointsAt", "intends"])
def test_command_edges_have_domain_and_range(onto, edge):
    assert onto.value(RS[edge], RDFS.domain) == RS.Manipulator
    assert onto.value(RS[edge], RDFS.range) is not None
    assert (RS[edge], RDFS.subPropertyOf, RS.actsOn) in onto


def test_value_partitions_are_covering_unions_of_disjoint_values(onto):
    for partition, values in ((RS.MaterialPartition, {"Centric", "Glass", "Hard", "Iron", "Paper", "Plastic", "ThinPlastic", "Wood"}),
                              (RS.TemperatureValuePartition, {"BurningHot", "Cold", "Hot"})):
        union = onto.value(onto.value(partition, OWL.equivalentClass), OWL.unionOf)
        assert {str(m)[len(str(RS)):] for m in onto.items(union)} == values


def test_owlready2_reads_the_file():
    import owlready2

    with resources.ontology_file() as path:
        world = owlready2.World()
        loaded = world.get_ontology(path.as_uri()).load()
        assert len(list(loaded.classes())) >= 65
        assert world["https://w3id.org/rsk/onto#HotWater"] is not None


def test_every_authors_concept_has_a_term_here(onto, authors_owl):
    """Each of the authors' 65 classes and 10 properties maps to a term by local name or altLabel."""
    authors = Graph().parse(authors_owl, format="xml")
    ours = {str(s)[len(str(RS)):]: s for s in onto.subjects() if isinstance(s, URIRef) and s.startswith(str(RS))}
    alt = {str(o): s for s, o in onto.subject_objects(SKOS.altLabel)}
    names = {str(s).split("#")[-1] for t in (OWL.Class, OWL.ObjectProperty)
             for s in authors.subjects(RDF.type, t) if isinstance(s, URIRef)}
    assert len(names) == 75
    missing = {n for n in names if n not in ours and n not in alt}
    assert missing == set()
    assert alt["Operator"] == RS.Manipulator and alt["hasGenericTemperature"] == RS.hasTemperature
    assert alt["hasFoodInsideGeneric"] == RS.contains

