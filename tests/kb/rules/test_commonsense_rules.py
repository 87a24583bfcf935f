"""The commonsense rules over time (shapes/commonsense.ttl): one violating graph per rule, each
caught with its specific message, by every engine; the one-pass and streaming forms agree with
the standard engines."""
from __future__ import annotations

import random

import pytest
from rdflib import RDF, Dataset, Graph, URIRef

from rsk.kb.rules.shacl import RS, StreamValidator, load_shapes, validate
from rsk.kb.rules.temporal_rules import RULE_QUERIES, recognised_rules

from ._shacl_graphs import ACTIONS, CLASSES, TBOX, clip, trig

ENGINES = ["fast", "turbo", pytest.param("pyshacl", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def tbox() -> Graph:
    return Graph().parse(data=TBOX, format="turtle")


def run(tbox, *clips, engine="fast"):
    return validate(Dataset().parse(data=trig(*clips), format="trig"), ontology=tbox, engine=engine)


def lines(report, rule=None):
    return [r.line() for r in report.results if rule is None or r.rule == rule]


CASES = {
    "pour source never grasped": (
        [clip(0, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl")],
        "PourSourceGraspedShape",
        "[Violation] clip 0 (0.0–1.0 s): wam pours cold_water from glass_cup, but glass_cup was never grasped",
    ),
    "pour source grasped by another agent": (
        [clip(0, "grasping", "human", "glass_cup"),
         clip(1, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl")],
        "PourSourceGraspedShape",
        "[Violation] clip 1 (0.5–1.5 s): wam pours cold_water from glass_cup, but glass_cup was never grasped",
    ),
    "pour source released in between": (
        [clip(0, "grasping", "wam", "glass_cup"), clip(1, "releasing", "wam", "glass_cup"),
         clip(2, "moving", "wam", "glass_cup"),
         clip(3, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl")],
        "PourSourceNotReleasedShape",
        "[Violation] clip 3 (1.5–2.5 s): wam pours cold_water from glass_cup, but released glass_cup "
        "in clip 1 and did not grasp it again",
    ),
    "release without grasp": (
        [clip(0, "releasing", "human", "paper_cup")],
        "ReleaseAfterGraspShape",
        "[Violation] clip 0 (0.0–1.0 s): human releases paper_cup, but had not grasped paper_cup since it last let go of it",
    ),
    "release after an earlier release": (
        [clip(0, "grasping", "human", "paper_cup"), clip(1, "releasing", "human", "paper_cup"),
         clip(2, "moving", "human", "glass_cup"), clip(3, "releasing", "human", "paper_cup")],
        "ReleaseAfterGraspShape",
        "[Violation] clip 3 (1.5–2.5 s): human releases paper_cup, but had not grasped paper_cup since it last let go of it",
    ),
    "hold without grasp": (
        [clip(0, "holding", "wam", "plastic_bottle")],
        "HoldAfterGraspShape",
        "[Warning] clip 0 (0.0–1.0 s): wam holds plastic_bottle, but had not grasped plastic_bottle since it last let go of it",
    ),
    "wam holds two objects": (
        [clip(0, "grasping", "wam", "glass_cup"), clip(1, "grasping", "wam", "plastic_bottle")],
        "HandCapacityShape",
        "[Violation] clip 1 (0.5–1.5 s): wam would hold 2 objects at once, but a WAMArm holds at most 1",
    ),
    "human holds three objects": (
        [clip(0, "grasping", "human", "glass_cup"), clip(1, "grasping", "human", "paper_cup"),
         clip(2, "grasping", "human", "plastic_bottle")],
        "HandCapacityShape",
        "[Violation] clip 2 (1.0–2.0 s): human would hold 3 objects at once, but a HumanHand holds at most 2",
    ),
    "burning-hot water into a paper cup": (
        [clip(0, "grasping", "human", "glass_cup"),
         clip(1, "pouring", "human", "burning_hot_water", "glass_cup", "paper_cup")],
        "PourTemperatureShape",
        "[Violation] clip 1 (0.5–1.5 s): human pours burning_hot_water into paper_cup, but paper_cup "
        "cannot withstand BurningHot",
    ),
    "wam grasps what only a human can": (
        [clip(0, "grasping", "wam", "centric_bowl")],
        "GraspableShape",
        "[Violation] clip 0 (0.0–1.0 s): wam grasps centric_bowl, but the ontology says only other "
        "manipulators can grasp it (rs:isGraspableBy)",
    ),
}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("case", list(CASES), ids=lambda c: c.replace(" ", "-"))
def test_each_rule_catches_its_violation(tbox, case, engine):
    clips, rule, expected = CASES[case]
    report = run(tbox, *clips, engine=engine)
    assert lines(report, rule) == [expected]
    # the rule's violation is the only commonsense result: the cases are otherwise sound
    assert {r.rule for r in report.results} == {rule}
    assert report.conforms is (expected.startswith("[Warning]"))


GOOD = [
    clip(0, "grasping", "wam", "glass_cup"), clip(1, "grasping", "wam", "glass_cup"),
    clip(2, "holding", "wam", "glass_cup"),
    clip(3, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl"),
    clip(4, "releasing", "wam", "glass_cup"), clip(5, "releasing", "wam", "glass_cup"),
    clip(6, "grasping", "human", "glass_cup"), clip(7, "grasping", "human", "plastic_bottle"),
    clip(8, "pouring", "human", "cold_water", "plastic_bottle", "paper_cup"),
    clip(9, "releasing", "human", "glass_cup"),
    clip(10, "grasping", "human", "centric_bowl"),
]


@pytest.mark.parametrize("engine", ENGINES)
def test_sound_stream_conforms(tbox, engine):
    report = run(tbox, *GOOD, engine=engine)
    assert report.results == [], lines(report)
    assert report.conforms


def random_stream(seed: int, n: int) -> list[str]:
    rng = random.Random(seed)
    clips = []
    for k in range(n):
        action = rng.choice(["grasping", "grasping", "releasing", "holding", "pouring"])
        agent = rng.choice(["wam", "human"])
        if action == "pouring":
            clips.append(clip(k, action, agent, rng.choice(["cold_water", "burning_hot_water", "rice"]),
                              rng.choice(["glass_cup", "plastic_bottle"]),
                              rng.choice(["paper_cup", "centric_bowl", "glass_cup"])))
        else:
            clips.append(clip(k, action, agent, rng.choice(["glass_cup", "plastic_bottle", "centric_bowl", "paper_cup"])))
    return clips


def keyed(report):
    return sorted((r.focus, r.rule, r.severity, r.message) for r in report.results)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_fast_agrees_with_turbo_on_random_streams(tbox, seed):
    clips = random_stream(seed, 40)
    fast, turbo = run(tbox, *clips, engine="fast"), run(tbox, *clips, engine="turbo")
    assert keyed(fast) == keyed(turbo)
    assert len(fast.results) > 5  # the random streams do break rules


@pytest.mark.slow
def test_fast_agrees_with_pyshacl_reference(tbox):
    clips = random_stream(4, 12)
    fast, reference = run(tbox, *clips, engine="fast"), run(tbox, *clips, engine="pyshacl")
    assert keyed(fast) == keyed(reference)
    assert len(reference.results) > 2


def stream_results(tbox, clips_args):
    sv = StreamValidator(ontology=tbox)
    out = []
    for k, (action, agent, patient, *rest) in enumerate(clips_args):
        roles = {}
        for role, token in zip((RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination),
                               (agent, patient, *rest)):
            roles[role] = (URIRef(f"urn:rsk:run:t/entity/{token}"), RS[CLASSES[token]])
        out += sv.check_clip(URIRef(f"urn:rsk:run:t/clip/{k}"), k, 0.5 * k, 0.5 * k + 1.0,
                             RS[ACTIONS[action]], roles)
    return out


@pytest.mark.parametrize("seed", [5, 6])
def test_streaming_check_agrees_with_whole_graph(tbox, seed):
    rng = random.Random(seed)
    args = []
    for _ in range(40):
        action = rng.choice(["grasping", "releasing", "holding", "pouring"])
        agent = rng.choice(["wam", "human"])
        if action == "pouring":
            args.append((action, agent, rng.choice(["cold_water", "burning_hot_water"]),
                         rng.choice(["glass_cup", "plastic_bottle"]), rng.choice(["paper_cup", "centric_bowl"])))
        else:
            args.append((action, agent, rng.choice(["glass_cup", "plastic_bottle", "centric_bowl"])))
    streamed = stream_results(tbox, args)
    whole = run(tbox, *(clip(k, *a) for k, a in enumerate(args)), engine="turbo")
    commonsense = [r for r in whole.results if r.shape in RULE_QUERIES]
    assert sorted((r.focus, r.rule, r.message) for r in streamed) == \
        sorted((r.focus, r.rule, r.message) for r in commonsense)
    assert all(r.clip_index is not None and r.start is not None for r in streamed)


def test_streaming_check_runs_core_shapes_on_the_clip_graph(tbox):
    data = Dataset().parse(data=trig(clip(0, "grasping", "wam", "glass_cup", confidence=1.5)), format="trig")
    c = URIRef("urn:rsk:run:t/clip/0")
    g = Graph()
    g += data.graph(c)
    g += data.default_graph.triples((c, None, None))
    g += data.default_graph.triples((None, RDF.type, RS.Run))  # as the run's first clip states
    sv = StreamValidator(ontology=tbox)
    results = sv.check_clip(c, 0, 0.0, 1.0, RS.Grasping,
                            {RS.hasAgent: (URIRef("urn:rsk:run:t/entity/wam"), RS.WAMArm),
                             RS.hasPatient: (URIRef("urn:rsk:run:t/entity/glass_cup"), RS.GlassCup)},
                            graph=g)
    assert [r.line() for r in results] == [
        "[Violation] clip 0 (0.0–1.0 s): a clip's rs:confidence is at most one xsd:double in [0, 1] (value: 1.5)"]


def test_bundled_rules_are_all_recognised():
    """The one-pass rules implement exactly the bundled queries: edit a query, update the pass."""
    assert set(map(str, recognised_rules(load_shapes()))) == set(RULE_QUERIES)


def test_an_edited_rule_goes_to_the_standard_engine(tbox):
    shapes = load_shapes()
    shape = URIRef("https://w3id.org/rsk/shapes#ReleaseAfterGraspShape")
    sh = "http://www.w3.org/ns/shacl#"
    constraint = shapes.value(shape, URIRef(sh + "sparql"))
    select = shapes.value(constraint, URIRef(sh + "select"))
    # drop the "consecutive clips" allowance: a repeated release now counts
    edited = str(select).replace("FILTER (?p = ?k - 1)", "FILTER (?p = ?k - 1000)")
    shapes.set((constraint, URIRef(sh + "select"), type(select)(edited)))
    assert shape not in recognised_rules(shapes)
    clips = [clip(0, "grasping", "wam", "glass_cup"), clip(1, "releasing", "wam", "glass_cup"),
             clip(2, "releasing", "wam", "glass_cup")]
    data = Dataset().parse(data=trig(*clips), format="trig")
    report = validate(data, shapes=shapes, ontology=tbox, engine="fast")
    assert [r.clip_index for r in report.results if r.rule == "ReleaseAfterGraspShape"] == [2]
    assert run(tbox, *clips).results == []
