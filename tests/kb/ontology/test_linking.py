"""Entity linking: every RS-RGBD word to its contract term, close matches with a score, unknowns."""
from __future__ import annotations

import pytest
from rdflib import Graph, URIRef

from rsk.kb.ontology.command import Linker
from rsk.kb.ontology.linking import Link, normalise, split_name
from rsk.kb.ontology.terms import RS
from rsk.kb.ontology.knowledge import load_graph

from ...conftest import VOCABULARY

AUTHORS = "http://www.semanticweb.org/zone/ontologies/2019/11/object_onto#"



@pytest.fixture(scope="module")
def linker() -> Linker:
    return Linker.default()


@pytest.mark.parametrize("token", sorted(VOCABULARY))
def test_every_vocabulary_word_links_exactly(linker: Linker, token: str):
    assert linker.link(token) == Link(token, VOCABULARY[token], 1.0, "exact")


@pytest.mark.parametrize("text", ["centric mug", "Centric_Mug", "CentricMug", "rs:CentricMug",
                                  "https://w3id.org/rsk/onto#CentricMug", "centric-mug"])
def test_labels_names_and_curies_link_exactly(linker: Linker, text: str):
    link = linker.link(text)
    assert (link.term, link.method, link.score) == (RS.CentricMug, "exact", 1.0)


def test_typo_resolves_by_close_match_with_its_score(linker: Linker):
    link = linker.link("centric_mugg")
    assert link.term == RS.CentricMug and link.method == "close"
    assert link.score == pytest.approx(2 * 11 / 23, abs=1e-4)  # difflib ratio of the normalised names


def test_unknown_word_is_unknown_not_a_guess(linker: Linker):
    link = linker.link("flying_saucer")
    assert link.term is None and link.method == "unknown" and 0 < link.score < linker.threshold


def test_threshold_decides_between_close_and_unknown():
    graph = load_graph(None)
    assert Linker(graph, threshold=0.99).link("centric_mugg").method == "unknown"
    assert Linker(graph, threshold=0.5).link("centric_mugg").method == "close"
    with pytest.raises(ValueError):
        Linker(graph, threshold=0)


def test_tie_between_two_terms_is_unknown():
    graph = Graph().parse(data="""
        @prefix owl: <http://www.w3.org/2002/07/owl#> . @prefix ex: <http://example.org/> .
        ex:GlassCup a owl:Class . ex:GlassCap a owl:Class .""", format="turtle")
    link = Linker(graph).link("glass_cep")
    assert link.method == "unknown" and link.term is None and link.score >= 0.8


def test_labels_win_over_local_names():
    graph = Graph().parse(data="""
        @prefix owl: <http://www.w3.org/2002/07/owl#> . @prefix ex: <http://example.org/> .
        @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
        ex:Mug a owl:Class . ex:Tasse a owl:Class ; rdfs:label "mug"@en .""", format="turtle")
    assert Linker(graph).link("mug").term == URIRef("http://example.org/Tasse")


def test_foreign_ontology_without_labels_links_by_split_names(authors_owl):
    linker = Linker(load_graph(authors_owl))
    assert linker.link("centric_mug") == Link("centric_mug", URIRef(AUTHORS + "CentricMug"), 1.0, "exact")
    assert linker.link("wam_arm").term == URIRef(AUTHORS + "WAMArm")
    assert linker.link("cold_water").term == URIRef(AUTHORS + "ColdWater")
    assert linker.link("glass_cupp").method == "close"
    # no class is called `human` there (only HumanHand): honest unknown, not a guess
    assert linker.link("human").method == "unknown"


def test_linker_is_shared_per_graph_and_rebuilt_when_the_graph_grows():
    graph = Graph().parse(data="@prefix owl: <http://www.w3.org/2002/07/owl#> . "
                               "<http://example.org/Cup> a owl:Class .", format="turtle")
    first = Linker.for_graph(graph)
    assert Linker.for_graph(graph) is first
    assert first.link("saucer").method == "unknown"
    graph.parse(data="@prefix owl: <http://www.w3.org/2002/07/owl#> . "
                     "<http://example.org/Saucer> a owl:Class .", format="turtle")
    assert Linker.for_graph(graph).link("saucer").term == URIRef("http://example.org/Saucer")


def test_normalise_and_split():
    assert normalise(" Cold_Water ") == "cold water"
    assert split_name("WAMArm") == "wam arm"
    assert split_name("HotWater") == "hot water"


def test_command_word_is_the_inverse_of_linking(linker: Linker):
    """Each term's rs:commandWord links back to it exactly, and the words are unique."""
    from rsk.kb.ontology.linking import command_word

    graph = linker.graph
    terms = set(graph.subjects(RS.commandWord, None))
    assert len(terms) > 100
    words = [command_word(term, graph) for term in terms]
    assert len(set(words)) == len(words)
    for term, word in zip(terms, words):
        assert linker.link(word) == Link(word, term, 1.0, "exact")
    assert (command_word(RS.RobotArm, graph), command_word(RS.HumanHand, graph)) == ("robot", "human")
    assert command_word(RS.WaterKettle, graph) == "kettle" and command_word(RS.Cereal, graph) == "cereal_flake"
    assert command_word(RS.PhysicalObject, graph) is None
