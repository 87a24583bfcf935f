"""Words for what a camera saw: object names through the ontology's synsets, the action filter over
the task grammar, and whole sentences grounded from scene measurements."""
from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from rdflib import Graph, URIRef

from rsk.captioner.perception.scene import Scene, SceneObject
from rsk.kb.ontology.command import parse
from rsk.kb.ontology.grounding import ActionFilter, Grounder, ObjectNamer
from rsk.kb.ontology.knowledge import load_graph
from rsk.kb.ontology.synsets import WN30
from rsk.kb.ontology.terms import RS
from rsk.kb.resources import ontology_file

WATER_BOTTLE, COFFEE_MUG, TEAPOT = "n04557648", "n03063599", "n04398044"


@pytest.fixture(scope="module")
def namer() -> ObjectNamer:
    return ObjectNamer(load_graph(None))


def scene(displacement=0.0, surroundings=0.0, reach=math.inf, motion=0.1, synsets=None, human=0.1) -> Scene:
    obj = SceneObject(0, (0.4, 0.4, 0.5, 0.5), synsets or {WATER_BOTTLE: 0.9}, 0.9, displacement, surroundings,
                      reach, True, False, 1.0)
    return Scene((obj,), motion, None, 0.0, 0.0, human, 10)


def test_a_split_synset_backs_off_to_the_class_all_its_matches_share(namer):
    # ImageNet's water bottle is exact WaterBottle and close to both PlasticBottle and HardBottle
    named = namer.name({WATER_BOTTLE: 0.9})
    assert named.term == RS.Bottle and named.token == "bottle"
    assert named.confidence == pytest.approx(0.9)  # all the evidence is a bottle's; 0.9 that it is an object
    dist, mass = namer.distribution({WATER_BOTTLE: 0.9})
    assert dist[RS.WaterBottle] == pytest.approx(0.5) and dist[RS.Container] == pytest.approx(1.0)


def test_a_generic_word_is_exactly_its_class_only_as_far_as_the_evidence_lies_on_it(namer):
    """A label names the most specific class it can; the share of a named class's evidence on the class
    itself (not on a subclass) is how often a generic word is the label's word."""
    assert namer.name({WATER_BOTTLE: 0.9}).exact == 0.0  # `bottle`: all of it on plastic and hard bottles
    assert namer.name({COFFEE_MUG: 0.8}).exact == 1.0  # `coffee_mug`: no subclass has any of it
    assert namer.name({TEAPOT: 0.7}).exact == 1.0


def test_an_exact_match_with_most_of_the_evidence_is_named_specifically(namer):
    named = namer.name({COFFEE_MUG: 0.8})
    assert named.term == RS.CoffeeMug and named.share == pytest.approx(2 / 3)
    assert namer.name({TEAPOT: 0.7, "n03063689": 0.2}).token == "teapot"  # teapot beats coffeepot
    assert namer.name({"n01440764": 0.9}) is None  # a tench is no object of the ontology


def test_every_named_word_parses_in_a_grasp_sentence(namer):
    for wnid in namer.synsets:
        named = namer.name({wnid: 1.0})
        assert parse(f"robot grasp {named.token}").roles[RS.hasPatient].term == named.term


def test_the_ontology_is_the_source_of_names(tmp_path):
    """Edit one synset mapping in a copy of the ontology: the same evidence gets another word."""
    with ontology_file() as path:
        text = path.read_text(encoding="utf-8")
    bottle = f"{WN30}04557648-n"
    assert text.count(bottle) == 3  # WaterBottle exact, PlasticBottle and HardBottle close
    # the water-bottle synset now means a teapot, exactly and only
    edited = re.sub(rf'<skos:(exact|close)Match rdf:resource="{re.escape(bottle)}"/>', "", text)
    edited = edited.replace(f'<skos:exactMatch rdf:resource="{WN30}04398044-n"/>',
                            f'<skos:exactMatch rdf:resource="{WN30}04398044-n"/><skos:exactMatch rdf:resource="{bottle}"/>')
    copy = tmp_path / "edited.owl"
    copy.write_text(edited, encoding="utf-8")
    graph = Graph().parse(copy, format="xml")
    assert ObjectNamer(load_graph(None)).name({WATER_BOTTLE: 0.9}).token == "bottle"
    assert ObjectNamer(graph).name({WATER_BOTTLE: 0.9}).token == "teapot"


def test_the_action_filter_follows_the_task_grammar():
    f = ActionFilter()
    steps = [(0.0, 0.0, math.inf, 0.2)] * 2 + [(0.0, 0.5, 0.2, 0.2)] * 3 + [(1.0, 0.6, 0.2, 0.2)] * 3 \
        + [(0.0, 0.5, 0.3, 0.2)] * 3 + [(0.0, 0.0, math.inf, 0.2)] * 3
    said = []
    for d, s, r, m in steps:
        belief = f.update(f.likelihoods(d, s, r, m))
        said.append(max(belief, key=belief.get))
    runs = [a for i, a in enumerate(said) if i == 0 or said[i - 1] != a]
    assert runs == ["empty_move", "grasp", "move", "release", "empty_move"]


def test_a_still_object_near_the_hand_before_any_move_is_a_grasp_not_a_release():
    f = ActionFilter()
    belief = {}
    for _ in range(3):
        belief = f.update(f.likelihoods(0.0, 0.5, 0.2, 0.2))
    assert belief["grasp"] > 0.5 > belief["release"]


def test_grounded_sentences_parse_and_carry_a_class_and_confidence_per_word():
    g = Grounder.default()
    first = g.ground(scene())
    assert first.text == "robot empty_move" and first.words[0].term == RS.RobotArm
    for _ in range(3):
        grasp = g.ground(scene(surroundings=0.5, reach=0.2))
    assert grasp.text == "robot grasp bottle"
    assert [w.role for w in grasp.words] == ["agent", "action", "patient"]
    assert grasp.words[2].term == RS.Bottle and 0 < grasp.words[2].confidence <= 1
    assert grasp.decisions == pytest.approx(math.prod(w.confidence for w in grasp.words))
    # the water bottle's evidence lies on plastic and hard bottles, none on `bottle` itself: the word is sure
    # the object is a bottle, but a label names the specific bottle, so the sentence is right word for word
    # with probability 0
    assert grasp.exact_share == 0.0 and grasp.confidence == 0.0
    assert parse(grasp.text).roles[RS.hasPatient].term == RS.Bottle
    human = Grounder.default().ground(scene(human=0.95))
    assert human.words[0].token == "human" and human.words[0].confidence == pytest.approx(0.95)


def test_a_sentence_is_as_sure_of_its_object_as_the_run_is_that_it_is_the_one_acted_on():
    """The object word says what the region is; the sentence also claims it is the object acted on, and
    perception is only as sure of that as the share of the run's manipulation (focus) it has seen there.
    Alone, the object holds it all; beside one that drew three times its focus, a quarter. A sentence
    naming no object does not depend on it. The choice between perception's words and the model's is
    made on the decisions alone (ground_observation)."""
    def two(other_focus: float) -> Scene:
        acted = SceneObject(0, (0.4, 0.4, 0.5, 0.5), {TEAPOT: 0.9}, 0.9, 1.0, 0.5, 0.2, True, False, 1.0)
        other = SceneObject(1, (0.8, 0.8, 0.9, 0.9), {COFFEE_MUG: 0.9}, 0.9, 0.0, 0.0, 3.0, True, False, other_focus)
        return Scene((acted, other), 0.1, None, 0.0, 0.0, 0.1, 10)

    alone = Grounder.default().ground(scene(displacement=1.0, surroundings=0.5, reach=0.2, synsets={TEAPOT: 0.9}))
    shared = Grounder.default().ground(two(3.0))
    assert alone.text == shared.text == "robot move teapot" and alone.exact_share == shared.exact_share == 1.0
    assert alone.acted_share == pytest.approx(1.0) and shared.acted_share == pytest.approx(0.25)
    assert shared.decisions == pytest.approx(math.prod(w.confidence for w in shared.words))
    assert shared.confidence == pytest.approx(0.25 * shared.decisions) and shared.decisions == pytest.approx(alone.decisions)
    empty = Grounder.default().ground(Scene((), 0.3, None, 0.0, 0.0, 0.2, 10))
    assert empty.acted_share == 1.0 and empty.confidence == empty.decisions


def test_perception_keeps_its_words_on_its_decisions_and_reports_its_share():
    """A clip whose model is calibrated between perception's sentence confidence and its decisions: the
    words are perception's (chosen on the decisions), the clip's confidence counts the share."""
    import dataclasses

    from rsk.clip import ClipObservation
    from rsk.kb.ontology.grounding import ground_observation

    def two() -> Scene:
        acted = SceneObject(0, (0.4, 0.4, 0.5, 0.5), {TEAPOT: 0.9}, 0.9, 1.0, 0.5, 0.2, True, False, 1.0)
        other = SceneObject(1, (0.8, 0.8, 0.9, 0.9), {COFFEE_MUG: 0.9}, 0.9, 0.0, 0.0, 3.0, True, False, 3.0)
        return Scene((acted, other), 0.1, None, 0.0, 0.0, 0.1, 10)

    said = Grounder.default().ground(two())
    between = (said.confidence + said.decisions) / 2
    clip = ClipObservation(index=0, start_frame=0, end_frame=29, start=0.0, end=0.97, fps=30.0,
                           tokens=("wam", "grasp", "glass_cup"), probs=(0.9, 0.9, 0.9),
                           familiarity=0.01, sentence_confidence=between, scene=two())
    out = ground_observation(clip, Grounder.default())
    assert out.named_by == "perception" and " ".join(out.tokens) == said.text
    assert out.sentence_confidence == pytest.approx(said.confidence)
    kept = ground_observation(dataclasses.replace(clip, sentence_confidence=said.decisions + 0.01),
                              Grounder.default())
    assert kept.named_by == "model" and kept.tokens == ("wam", "grasp", "glass_cup")


def test_nothing_recognised_says_an_empty_move_without_evidence_for_it():
    """With nothing seen to act on, the sentence can only say `empty_move`, but nothing measured it: its
    confidence is the task grammar's alone and does not grow clip after clip (rendered objects in unseen
    colours, which the ImageNet head does not know, were named `robot empty_move` at 0.97 while the arm
    grasped and poured). An object seen standing still far from the manipulator does make it sure."""
    g = Grounder.default()
    empty = Scene((), 0.3, None, 0.0, 0.0, 0.2, 10)
    said = [g.ground(empty) for _ in range(10)]
    assert {s.text for s in said} == {"robot empty_move"}
    assert max(s.words[1].confidence for s in said) < 0.7
    assert said[-1].words[1].confidence <= said[0].words[1].confidence
    seen = Grounder.default()
    far = [seen.ground(scene(surroundings=0.0, reach=5.0, motion=0.1)) for _ in range(10)]
    assert far[-1].text == "robot empty_move" and far[-1].words[1].confidence > 0.9


@pytest.mark.slow
def test_the_ontology_names_a_real_crop_and_an_edited_mapping_renames_it(tmp_path):
    """A real frame (the paper's RS-RGBD example, validation only): the ImageNet head finds the bottle,
    the bundled ontology names it; the same region, named through a copy of the ontology whose
    water-bottle synset now means a teapot, gets the word `teapot`."""
    import json

    import cv2
    import numpy as np

    from rsk.captioner.imagenet import imagenet_index
    from rsk.captioner.perception.regions import load_region_scorer, regions

    real = Path(__file__).resolve().parents[3].parent / "shared" / "realvideo"
    if not (real / "labels.jsonl").is_file():
        pytest.skip(f"{real} not present (the real development clips live outside the repository)")
    entry = next(json.loads(line) for line in (real / "labels.jsonl").read_text().splitlines() if "human_rgb" in line)
    ok, frame = cv2.VideoCapture(str(real / entry["clip"])).read()
    assert ok
    index = imagenet_index()
    namer = ObjectNamer(load_graph(None))
    keep = np.array(sorted(index[s] for s in namer.synsets if s in index))  # those ImageNet-1k has
    found = regions(load_region_scorer().logits(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)), keep=keep)
    bottle = next(r for r in found if r.top(1, keep)[0][0] == WATER_BOTTLE)
    evidence = dict(bottle.top(5, keep))
    assert namer.name(evidence).token in {"bottle", "water_bottle"}

    with ontology_file() as path:
        text = path.read_text(encoding="utf-8")
    wn = f"{WN30}04557648-n"
    edited = re.sub(rf'<skos:(exact|close)Match rdf:resource="{re.escape(wn)}"/>', "", text)
    edited = edited.replace(f'<skos:exactMatch rdf:resource="{WN30}04398044-n"/>',
                            f'<skos:exactMatch rdf:resource="{WN30}04398044-n"/><skos:exactMatch rdf:resource="{wn}"/>')
    copy = tmp_path / "edited.owl"
    copy.write_text(edited, encoding="utf-8")
    assert ObjectNamer(Graph().parse(copy, format="xml")).name(evidence).token == "teapot"
