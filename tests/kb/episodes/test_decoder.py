"""The task grammar read from the ontology, and the decoder that smooths clips into steps."""
from __future__ import annotations

import numpy as np
import pytest
from rdflib import OWL, RDFS, Graph, URIRef

from rsk.errors import OntologyLoadError
from rsk.kb.episodes.decoder import decode, expect_next, filtered, observation, raw_steps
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


def _mass(posterior, action):
    return sum(p for key, _, p in posterior if key.action == action)


def test_the_filtered_posterior_is_a_distribution_that_agrees_with_viterbi(grammar):
    obs = clips(("wam empty_move", 3, 0.95), ("wam grasp glass_cup", 1, 0.9))
    posterior = filtered(obs, grammar)
    assert abs(sum(p for _, _, p in posterior) - 1.0) < 1e-9
    assert [p for _, _, p in posterior] == sorted((p for _, _, p in posterior), reverse=True)
    assert posterior[0][0] == decode(obs, grammar)[-1].key
    # online, a lone clip of a new step is not yet sure: the filter keeps what came before possible
    assert 0.5 < posterior[0][2] < 1.0


def test_a_step_past_its_usual_length_is_probably_over(grammar):
    # a grasp lasts 0.78 ± 0.17 s in the training videos: after three clips (1.5 s) that still say grasp,
    # the hand more probably holds already (the captioner lags); after one, it surely grasps
    short = filtered(clips(("wam empty_move", 3, 0.95), ("wam grasp glass_cup", 1, 0.9)), grammar, lag=0.0)
    long = filtered(clips(("wam empty_move", 3, 0.95), ("wam grasp glass_cup", 3, 0.9)), grammar, lag=0.0)
    assert _mass(short, "hold") < 0.01 < 0.1 < _mass(long, "hold")


def test_the_first_clip_of_a_step_may_still_report_the_one_before(grammar):
    obs = clips(("wam empty_move", 3, 0.95), ("wam grasp glass_cup", 2, 0.9))
    assert _mass(filtered(obs, grammar, lag=0.37), "hold") > 5 * _mass(filtered(obs, grammar, lag=0.0), "hold")


def test_the_tracker_expects_the_step_after_the_probable_current_one(grammar):
    from rsk.kb.episodes.episode import Tracker

    tracker = Tracker(grammar)
    said = [tracker.add(o) for o in clips(("wam empty_move", 3, 0.95), ("wam grasp glass_cup", 3, 0.9))]
    assert (said[3].key.action, said[3].key.obj) == ("hold", "glass_cup")  # grasping: a hold comes next
    assert (said[5].key.action, said[5].key.obj) == ("move", "glass_cup")  # the grasp is probably over
    assert all(0 < e.probability <= 1 for e in said)


def test_the_array_forms_equal_the_definitions(grammar):
    from rsk.kb.episodes.decoder import candidates, emission, emissions, transition, transition_matrix

    obs = clips(("human empty_move", 2, 0.95), ("human point paper_cup", 2, 0.8), ("wam empty_move", 2, 0.9),
                ("wam grasp glass_cup", 2, 0.9), ("wam hold glass_cup with cold_water", 2, 0.7),
                ("wam pour cold_water from glass_cup to centric_bowl", 3, 0.95), ("wam move glass_cup", 1, 0.6),
                ("wam release glass_cup", 1, 0.9), ("none", 1, 0.5))
    obs.append(observation("wam flies away", 9.0, 10.0))  # says nothing usable
    states = candidates(obs, grammar)
    assert len(states) > 25
    matrix = transition_matrix(states, grammar, 0.5)
    expected = [[transition(grammar, a, b, 0.5) for b in states] for a in states]
    assert np.allclose(matrix, expected, rtol=0, atol=1e-9)
    assert np.allclose(emissions(obs, states), [[emission(o, s.key) for s in states] for o in obs], rtol=0, atol=1e-9)


def test_learned_contexts_count_per_workcell_and_step_before(grammar):
    """learn_transitions counts, per set of agents present, what followed each step after the step before:
    a human alone grasps after pointing, a human beside a WAM hands over; the table of all videos is the
    same as without contexts."""
    from rsk.kb.episodes.decoder import learn_transitions

    alone = [(0, 1, "human empty_move"), (1, 2, "human point glass_cup"), (2, 3, "human empty_move"),
             (3, 4, "human grasp glass_cup")]
    shared = [(0, 1, "human empty_move"), (1, 2, "human point glass_cup"), (2, 3, "human empty_move"),
              (3, 4, "wam empty_move"), (4, 5, "wam grasp glass_cup")]
    table = learn_transitions([alone, shared], grammar, agents=[None, ["wam", "human"]])
    cells = table["contexts"]
    assert set(cells) == {"human", "human+wam"}
    assert cells["human"]["Pointing EmptyMoving"] == {"Grasping": 1}
    assert cells["human+wam"]["Pointing EmptyMoving"] == {"other:EmptyMoving": 1}
    assert cells["human+wam"]["^ EmptyMoving"] == {"Pointing": 1}
    assert cells["human+wam"]["other:EmptyMoving EmptyMoving"] == {"Grasping": 1}
    assert table["counts"]["EmptyMoving"] == {"Pointing": 2, "Grasping": 2, "other:EmptyMoving": 1}
    assert {k: v for k, v in learn_transitions([alone, shared], grammar).items() if k != "contexts"} == \
        {k: v for k, v in table.items() if k != "contexts"}


def test_a_declared_workcell_changes_what_comes_next(grammar):
    """The bundled table (learned from the training videos): after a pointing and the withdraw, a human
    alone grasps what it pointed at, a human who shares the cell with a WAM hands over to it; at the first
    reach, beside a WAM, the human points. Without a workcell the expectation is what it was."""
    from rsk.kb.episodes.decoder import parse_workcell

    after_point = decode(clips(("human empty_move", 3, 0.95), ("human point glass_cup", 3, 0.95),
                               ("human empty_move", 3, 0.95)), grammar)
    plain = expect_next(after_point, grammar)
    assert expect_next(after_point, grammar, workcell=("human",)).key == plain.key
    assert (plain.key.agent, plain.key.action, plain.key.obj) == ("human", "grasp", "glass_cup")
    handed = expect_next(after_point, grammar, workcell=parse_workcell("human,wam"))
    assert (handed.key.agent, handed.key.action) == ("wam", "empty_move") and 0.5 < handed.probability <= 1
    first = decode(clips(("human empty_move", 3, 0.95)), grammar)
    assert expect_next(first, grammar).key.action == "grasp"
    assert expect_next(first, grammar, workcell=("human", "wam")).key.action == "point"


@pytest.mark.parametrize("text", ["", " , ", "human,robbot", "glass_cup"])
def test_a_workcell_names_manipulator_words_only(text):
    from rsk.errors import UsageError
    from rsk.kb.episodes.decoder import parse_workcell

    with pytest.raises(UsageError, match="--agents"):
        parse_workcell(text)
    assert parse_workcell("wam, human,wam") == ("wam", "human")


def test_a_tie_between_next_steps_is_broken_alike_in_every_run():
    """After a release with no pour before it (every training video pours first) the grammar's five
    successors tie; the expectation named whichever the string hashes of that process listed first
    (`grasp`, `empty_move`, `none` or `intend` across PYTHONHASHSEED values), so one video's graph
    differed from run to run."""
    import os
    import subprocess
    import sys

    code = ("from rsk.kb.episodes.decoder import decode, expect_next, observation\n"
            "from rsk.kb.episodes.grammar import TaskGrammar\n"
            "g = TaskGrammar.load()\n"
            "said = ['wam grasp glass_cup'] * 3 + ['wam move glass_cup'] * 4 + ['wam release glass_cup'] * 3\n"
            "obs = [observation(t, k / 2, k / 2 + 1, [0.95] * len(t.split()), 0.95) for k, t in enumerate(said)]\n"
            "e = expect_next(decode(obs, g), g)\n"
            "print(e.key.sentence, e.probability)\n")
    said = set()
    for seed in range(6):
        env = {**os.environ, "PYTHONHASHSEED": str(seed)}
        said.add(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                                timeout=300).stdout.strip())
    assert said == {"wam empty_move 0.1"}, said
