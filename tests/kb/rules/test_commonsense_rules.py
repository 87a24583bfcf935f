"""The commonsense rules over time (shapes/commonsense.ttl): one violating graph per rule, each
caught with its specific message, by every engine; the streaming check gives the whole-graph
results, for the bundled rules, an edited rule and a rule a user adds, against pySHACL."""
from __future__ import annotations

import random

import pytest
from rdflib import RDF, Dataset, Graph, Literal, URIRef

from rsk.kb.rules.shacl import RS, SH, StreamValidator, load_shapes, validate

from ._shacl_graphs import ACTIONS, CLASSES, PREFIXES, TBOX, clip, trig

ENGINES = ["auto", pytest.param("pyshacl", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def tbox() -> Graph:
    return Graph().parse(data=TBOX, format="turtle")


def run(tbox, *clips, engine="auto", shapes=None):
    return validate(Dataset().parse(data=trig(*clips), format="trig"), ontology=tbox, engine=engine,
                    shapes=shapes)


def lines(report, rule=None):
    return [r.line() for r in report.results if rule is None or r.rule == rule]


CASES = {
    "pour source never grasped": (
        [clip(0, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl")],
        "PourSourceGraspedShape",
        "[Violation] clip 0 (0.0–1.0 s, confidence 0.90): wam pours cold_water from glass_cup, but glass_cup was never grasped",
    ),
    "pour source grasped by another agent": (
        [clip(0, "grasping", "human", "glass_cup"),
         clip(1, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl")],
        "PourSourceGraspedShape",
        "[Violation] clip 1 (0.5–1.5 s, confidence 0.90): wam pours cold_water from glass_cup, but glass_cup was never grasped",
    ),
    "pour source released in between": (
        [clip(0, "grasping", "wam", "glass_cup"), clip(1, "releasing", "wam", "glass_cup"),
         clip(2, "moving", "wam", "glass_cup"),
         clip(3, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl")],
        "PourSourceNotReleasedShape",
        "[Violation] clip 3 (1.5–2.5 s, confidence 0.90): wam pours cold_water from glass_cup, but released glass_cup "
        "in clip 1 and did not grasp it again",
    ),
    "release without grasp": (
        [clip(0, "releasing", "human", "paper_cup")],
        "ReleaseAfterGraspShape",
        "[Violation] clip 0 (0.0–1.0 s, confidence 0.90): human releases paper_cup, but had not grasped paper_cup since it last let go of it",
    ),
    "release after an earlier release": (
        [clip(0, "grasping", "human", "paper_cup"), clip(1, "releasing", "human", "paper_cup"),
         clip(2, "moving", "human", "glass_cup"), clip(3, "releasing", "human", "paper_cup")],
        "ReleaseAfterGraspShape",
        "[Violation] clip 3 (1.5–2.5 s, confidence 0.90): human releases paper_cup, but had not grasped paper_cup since it last let go of it",
    ),
    "hold without grasp": (
        [clip(0, "holding", "wam", "plastic_bottle")],
        "HoldAfterGraspShape",
        "[Warning] clip 0 (0.0–1.0 s, confidence 0.90): wam holds plastic_bottle, but had not grasped plastic_bottle since it last let go of it",
    ),
    "wam holds two objects": (
        [clip(0, "grasping", "wam", "glass_cup"), clip(1, "grasping", "wam", "plastic_bottle")],
        "HandCapacityShape",
        "[Violation] clip 1 (0.5–1.5 s, confidence 0.90): wam would hold 2 objects at once, but a WAMArm holds at most 1",
    ),
    "human holds three objects": (
        [clip(0, "grasping", "human", "glass_cup"), clip(1, "grasping", "human", "paper_cup"),
         clip(2, "grasping", "human", "plastic_bottle")],
        "HandCapacityShape",
        "[Violation] clip 2 (1.0–2.0 s, confidence 0.90): human would hold 3 objects at once, but a HumanHand holds at most 2",
    ),
    "burning-hot water into a paper cup": (
        [clip(0, "grasping", "human", "glass_cup"),
         clip(1, "pouring", "human", "burning_hot_water", "glass_cup", "paper_cup")],
        "PourTemperatureShape",
        "[Violation] clip 1 (0.5–1.5 s, confidence 0.90): human pours burning_hot_water into paper_cup, but paper_cup "
        "cannot withstand BurningHot",
    ),
    "wam grasps what only a human can": (
        [clip(0, "grasping", "wam", "centric_bowl")],
        "GraspableShape",
        "[Violation] clip 0 (0.0–1.0 s, confidence 0.90): wam grasps centric_bowl, but the ontology says only other "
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


def commonsense() -> Graph:
    from rsk.kb.resources import shapes_resources

    return load_shapes([next(p for p in shapes_resources() if p.name == "commonsense.ttl")])


@pytest.mark.slow
def test_auto_agrees_with_pyshacl_reference(tbox):
    clips = random_stream(4, 12)
    shapes = commonsense()
    auto = run(tbox, *clips, shapes=shapes)
    reference = run(tbox, *clips, engine="pyshacl", shapes=shapes)
    assert keyed(auto) == keyed(reference)
    assert len(reference.results) > 2


def stream_results(tbox, clips_args, shapes=None):
    """The streaming check of clips given as (action, agent, patient, source, destination)."""
    sv = StreamValidator(ontology=tbox, shapes=shapes)
    out = []
    for k, (action, agent, patient, *rest) in enumerate(clips_args):
        roles = {}
        for role, token in zip((RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination),
                               (agent, patient, *rest)):
            roles[role] = (URIRef(f"urn:rsk:run:t/entity/{token}"), RS[CLASSES[token]])
        out += sv.check_clip(URIRef(f"urn:rsk:run:t/clip/{k}"), k, 0.5 * k, 0.5 * k + 1.0,
                             RS[ACTIONS[action]], roles)
    return out


def random_args(seed: int, n: int = 40) -> list[tuple]:
    rng = random.Random(seed)
    args = []
    for _ in range(n):
        action = rng.choice(["grasping", "releasing", "holding", "pouring", "moving"])
        agent = rng.choice(["wam", "human"])
        if action == "pouring":
            args.append((action, agent, rng.choice(["cold_water", "burning_hot_water"]),
                         rng.choice(["glass_cup", "plastic_bottle"]), rng.choice(["paper_cup", "centric_bowl"])))
        else:
            args.append((action, agent, rng.choice(["glass_cup", "plastic_bottle", "centric_bowl"])))
    return args


def rows(results):
    return sorted((r.focus, r.rule, r.severity, r.message, r.clip_index) for r in results)


@pytest.mark.parametrize("seed", [5, 6])
def test_streaming_check_agrees_with_whole_graph(tbox, seed):
    args = random_args(seed)
    streamed = stream_results(tbox, args)
    whole = run(tbox, *(clip(k, *a) for k, a in enumerate(args)))
    rules = {str(s) for s in commonsense().subjects(RDF.type, SH.NodeShape)}
    commonsense_results = [r for r in whole.results if r.shape in rules]
    assert rows(streamed) == rows(commonsense_results)
    assert len(streamed) > 5  # the random streams do break rules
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
        "[Violation] clip 0 (0.0–1.0 s, confidence 1.50): a clip's rs:confidence is at most one xsd:double in [0, 1] (value: 1.5)"]


def test_bundled_rule_queries_are_valid_sparql():
    """load_shapes skips parsing the bundled queries (a tenth of a second each): this is their check."""
    from rdflib.plugins.sparql import prepareQuery

    shapes = commonsense()
    header = "".join(f"PREFIX {p}: <{ns}>\n" for p, ns in (
        ("rs", str(RS)), ("rdf", str(RDF)), ("rdfs", "http://www.w3.org/2000/01/rdf-schema#"),
        ("owl", "http://www.w3.org/2002/07/owl#")))
    queries = [str(q) for q in shapes.objects(None, SH.select)]
    assert len(queries) == 7
    for query in queries:
        prepareQuery(header + query.replace("$this", "?this"))


# --- rules edited or written by a user: streaming equals pySHACL on the whole graph ------------------

RELEASE = URIRef("https://w3id.org/rsk/shapes#ReleaseAfterGraspShape")
RELEASES = [("grasping", "wam", "glass_cup"), ("releasing", "wam", "glass_cup"),
            ("releasing", "wam", "glass_cup"), ("moving", "wam", "glass_cup"),
            ("releasing", "wam", "glass_cup"), ("grasping", "human", "plastic_bottle"),
            ("releasing", "human", "plastic_bottle"), ("releasing", "human", "plastic_bottle")]


def edited_release_rule(shapes: Graph | None = None) -> Graph:
    """ReleaseAfterGrasp without its allowance for a release captioned in consecutive clips (in the
    commonsense rules, or in `shapes`)."""
    shapes = commonsense() if shapes is None else shapes
    constraint = shapes.value(RELEASE, SH.sparql)
    select = shapes.value(constraint, SH.select)
    edited = str(select).replace("?released != ?k - 1,", "?released != ?k - 1000,")
    assert edited != str(select)
    shapes.set((constraint, SH.select, Literal(edited)))
    return shapes


@pytest.mark.slow
def test_an_edited_rule_streams_as_pyshacl_judges_the_whole_graph(tbox):
    shapes = edited_release_rule()
    whole = run(tbox, *(clip(k, *a) for k, a in enumerate(RELEASES)), engine="pyshacl", shapes=shapes)
    streamed = stream_results(tbox, RELEASES, shapes=shapes)
    assert rows(streamed) == rows(whole.results)
    # the edit took effect: the repeated releases of clips 2 and 7 count now; the bundled rule lets them go
    assert [r.clip_index for r in whole.results if r.rule == "ReleaseAfterGraspShape"] == [2, 4, 7]
    bundled = run(tbox, *(clip(k, *a) for k, a in enumerate(RELEASES)), shapes=commonsense())
    assert [r.clip_index for r in bundled.results if r.rule == "ReleaseAfterGraspShape"] == [4]


MOVE_RULE = PREFIXES + """
@prefix sh: <http://www.w3.org/ns/shacl#> .
@prefix ex: <http://example.org/rules#> .
ex: sh:declare [ sh:prefix "rs" ; sh:namespace "https://w3id.org/rsk/onto#"^^xsd:anyURI ] .
# a user's rule: moving a thing one does not hold (it is pushed, or the caption is wrong)
ex:MoveUnheldShape a sh:NodeShape ;
    sh:targetClass rs:Moving ;
    sh:severity sh:Warning ;
    sh:sparql [ a sh:SPARQLConstraint ;
        sh:message "{?agentName} moves {?objectName} without holding it" ;
        sh:prefixes ex: ;
        sh:select \"\"\"
SELECT $this ?agentName ?objectName WHERE {
  $this rs:hasAgent ?agent ; rs:hasPatient ?object ; rs:observedIn ?clip .
  ?clip rs:startState ?state .
  OPTIONAL { ?state rs:grip ?grip . ?grip rs:gripAgent ?agent ; rs:gripObject ?object ; rs:held ?holding }
  FILTER (!COALESCE(?holding, false))
  BIND (REPLACE(STR(?agent), "^.*[/#]", "") AS ?agentName)
  BIND (REPLACE(STR(?object), "^.*[/#]", "") AS ?objectName)
}\"\"\" ] .
"""
MOVES = [("moving", "wam", "glass_cup"), ("grasping", "wam", "glass_cup"), ("moving", "wam", "glass_cup"),
         ("releasing", "wam", "glass_cup"), ("moving", "wam", "glass_cup"), ("grasping", "human", "glass_cup"),
         ("moving", "human", "glass_cup"), ("moving", "wam", "glass_cup")]


@pytest.mark.slow
def test_a_new_rule_streams_as_pyshacl_judges_the_whole_graph(tbox, tmp_path):
    path = tmp_path / "moves.ttl"
    path.write_text(MOVE_RULE)
    shapes = load_shapes([path])  # the user's file, checked and loaded as `rsk validate --shapes` does
    whole = run(tbox, *(clip(k, *a) for k, a in enumerate(MOVES)), engine="pyshacl", shapes=shapes)
    streamed = stream_results(tbox, MOVES, shapes=shapes)
    assert rows(streamed) == rows(whole.results)
    assert [(r.clip_index, r.message) for r in whole.results] == [
        (0, "wam moves glass_cup without holding it"), (4, "wam moves glass_cup without holding it"),
        (7, "wam moves glass_cup without holding it")]
    assert run(tbox, *(clip(k, *a) for k, a in enumerate(MOVES)), shapes=shapes).results == whole.results


# --- a run as `rsk caption` records it today: word senses and expected next steps in the graph --------

RECORDED = ["wam grasp glass_cup", "wam release glass_cup", "wam release glass_cup", "wam empty_move",
            "wam release glass_cup", "human grasp plastic_bottle",
            "human pour cold_water from plastic_bottle to paper_cup", "human hold glass_cup"]


def recorded_run(shapes):
    """The captions recorded by the library's recorder as `rsk caption --validate` records them (every
    word with its class, each clip's expected next step): the store and the streaming results."""
    from rsk.clip import ClipObservation, WordSense
    from rsk.kb.episodes.expectation import Expectations
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    from rsk.kb.graph.recorder import StreamCheck, record
    from rsk.kb.graph.store import open_store
    from rsk.kb.ontology.linking import Linker

    linker = Linker.default()
    clips = []
    for k, caption in enumerate(RECORDED):
        tokens = tuple(caption.split())
        senses = tuple(WordSense(t, str(linker.link(t).term) if linker.link(t).term else None, 0.9) for t in tokens)
        clips.append(ClipObservation(k, 15 * k, 15 * k + 29, k / 2, k / 2 + 29 / 30, 30.0, tokens,
                                     (0.9,) * len(tokens), words=senses, named_by="model"))
    store = open_store(None)
    graph = DynamicGraph(store, base="urn:rsk:run:rec/", fps=30.0)
    streamed = []
    check = StreamCheck(StreamValidator(shapes=shapes), on_result=streamed.append)
    expectations = Expectations(graph)
    for _ in record(clips, graph, [check, expectations]):
        pass
    graph.finish()
    assert expectations.written > 0  # the graph carries rs:expectedNext nodes
    return store, streamed


@pytest.mark.slow
@pytest.mark.parametrize("rules", ["bundled", "edited"])
def test_a_recorded_run_streams_as_pyshacl_judges_the_saved_graph(rules, tmp_path):
    from rsk.kb.graph.sources import serialize

    shapes = load_shapes() if rules == "bundled" else edited_release_rule(load_shapes())
    store, streamed = recorded_run(shapes)
    saved = tmp_path / "run.trig"
    saved.write_bytes(serialize(store, "trig"))
    assert b"hasWordSense" in saved.read_bytes() and b"expectedNext" in saved.read_bytes()
    whole = validate(saved, engine="pyshacl", shapes=shapes)
    assert rows(streamed) == rows(whole.results)
    releases = [r.clip_index for r in whole.results if r.rule == "ReleaseAfterGraspShape"]
    assert releases == ([4] if rules == "bundled" else [2, 4])
