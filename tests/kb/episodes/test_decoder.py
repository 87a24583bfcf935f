"""The task grammar read from the ontology, and the decoder that smooths clips into steps."""
from __future__ import annotations

import pytest
from rdflib import OWL, RDFS, Graph, URIRef

from rsk.errors import OntologyLoadError
from rsk.kb.episodes.decoder import decode, expect_next, observation, raw_steps
from rsk.kb.episodes.grammar import TaskGrammar
from rsk.kb.ontology.knowledge import load_graph

RS = "https://w3id.org/rsk/onto#"


def clips(*spec):
    """(sentence, n clips, confidence) -> observations every 0.5 s, 1 s long."""
    out, k = [], 0
    for text, n, conf in spec:
        for _ in range(n):
            words = text.split()
            out.append(observation(text, k * 0.5, k * 0.5 + 1.0, [conf] * len(words), conf, ref=f"c{k}"))
            k += 1
    return out


@pytest.fixture(scope="module")
def grammar():
    return TaskGrammar.load()


def test_grammar_comes_from_the_ontology_axioms(grammar):
    assert grammar.allows("grasp", "hold") and grammar.allows("pour", "release")
    assert not grammar.allows("release", "pour") and not grammar.allows("empty_move", "hold")
    assert grammar.hand_before["grasp"] == "free" and grammar.hand_after["grasp"] == "holding"
    assert grammar.held_via["pour"] == "hasSource" and grammar.held_via["hold"] == "hasPatient"
    assert grammar.task_type({"empty_move", "grasp", "pour", "release"}).iri == RS + "PouringTask"
    assert grammar.task_type({"grasp", "move", "release"}).iri == RS + "TransportTask"
    assert grammar.task_type({"empty_move", "point"}).iri == RS + "PointingTask"


def test_removing_an_axiom_changes_the_grammar():
    onto = Graph()
    onto += load_graph(None)
    follows = URIRef(RS + "directlyFollowedBy")
    for r in list(onto.objects(URIRef(RS + "Releasing"), RDFS.subClassOf)):
        if (r, OWL.onProperty, follows) in onto:
            onto.remove((URIRef(RS + "Releasing"), RDFS.subClassOf, r))
    grammar = TaskGrammar.load(onto, transitions={})
    assert grammar.successors["release"] == frozenset()
    assert grammar.allows("grasp", "hold")


def test_an_ontology_without_task_model_is_refused():
    with pytest.raises(OntologyLoadError, match="no task model"):
        TaskGrammar.load(Graph(), transitions={})


def test_one_flickering_clip_is_smoothed_away(grammar):
    obs = clips(("human empty_move", 3, 0.95), ("human grasp glass_cup", 3, 0.95),
                ("human hold glass_cup with cold_water", 2, 0.9), ("human release glass_cup", 1, 0.5),
                ("human hold glass_cup with cold_water", 2, 0.9),
                ("human pour cold_water from glass_cup to centric_bowl", 5, 0.95))
    assert [s.key.sentence for s in raw_steps(obs)][3] == "human release glass_cup"
    steps = decode(obs, grammar)
    assert [s.key.sentence for s in steps] == [
        "human empty_move", "human grasp glass_cup", "human hold glass_cup with cold_water",
        "human pour cold_water from glass_cup to centric_bowl"]
    assert steps[2].clips == 5 and steps[2].refs == ("c6", "c7", "c8", "c9", "c10")


def test_the_held_object_stays_the_same_from_grasp_to_release(grammar):
    obs = clips(("wam grasp glass_cup", 3, 0.9), ("wam hold glass_cup with cold_water", 2, 0.9),
                ("wam hold paper_cup with cold_water", 1, 0.6), ("wam hold glass_cup with cold_water", 2, 0.9),
                ("wam release glass_cup", 3, 0.9))
    assert {s.key.obj for s in decode(obs, grammar)} == {"glass_cup"}


def test_sustained_evidence_survives_a_broken_rule(grammar):
    # a pour with no grasp before it, said confidently by six clips, stays a pour of six clips; the decoder
    # may explain the missing grasp with one clip of the reach (docs/episodes.md, "Limits")
    obs = clips(("human empty_move", 3, 0.95), ("human pour rice from rice_bag to iron_pot", 6, 0.95))
    steps = decode(obs, grammar)
    assert steps[-1].key.action == "pour" and steps[-1].clips == 6
    assert sum(s.clips for s in steps if s.key.action == "empty_move") >= 2


def test_expected_next_follows_the_grammar_and_the_pointed_target(grammar):
    obs = clips(("human empty_move", 3, 0.95), ("human point glass_cup", 3, 0.95), ("human empty_move", 3, 0.95))
    steps = decode(obs, grammar)
    nxt = expect_next(steps, grammar)
    assert nxt.key.action == "grasp" and nxt.key.obj == "glass_cup" and 0 < nxt.probability <= 1
    obs = clips(("wam grasp glass_cup", 3, 0.95), ("wam hold glass_cup with cold_water", 3, 0.95))
    nxt = expect_next(decode(obs, grammar), grammar)
    assert (nxt.key.agent, nxt.key.action, nxt.key.obj) == ("wam", "move", "glass_cup")
