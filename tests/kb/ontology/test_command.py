"""The command language: every sentence form, both vocabularies, errors that name word and place."""
from __future__ import annotations

import pytest
from rdflib import Graph
from rdflib.compare import isomorphic

from rsk.errors import ParseError
from rsk.kb.ontology.command import Command, Linker, command_graph, knowledge_terms, parse, sentence_graph
from rsk.kb.ontology.terms import RS
from rsk.kb.ontology.knowledge import entity_triples, load_graph
from rsk.kb.ontology.synsets import ancestors


@pytest.fixture(scope="module")
def linker() -> Linker:
    return Linker.default()


def shape(cmd: Command) -> tuple:
    """(action, {role: term}, [(s, p, o) terms]) of a command, for compact expectations."""
    roles = {role: link.term for role, link in cmd.roles.items()}
    edges = [(s.term, p, o.term) for s, p, o in cmd.edges]
    return cmd.action.term, roles, edges


@pytest.mark.parametrize("sentence, action, prop", [
    ("wam grasp glass_cup", RS.Grasping, RS.grasps),
    ("human release plastic_bottle", RS.Releasing, RS.releases),
    ("wam hold oil_bottle", RS.Holding, RS.holds),
    ("human move centric_mug", RS.Moving, RS.moves),
    ("kinova grasp paper_cup", RS.Grasping, RS.grasps),
])
def test_manipulator_action_object(linker, sentence, action, prop):
    agent, _, obj = sentence.split()
    assert shape(parse(sentence, linker)) == (
        action, {RS.hasAgent: linker.link(agent).term, RS.hasPatient: linker.link(obj).term},
        [(linker.link(agent).term, prop, linker.link(obj).term)])


def test_with_substance_is_a_contains_edge_not_an_event_role(linker):
    cmd = parse("wam hold plastic_bottle with water", linker)
    assert shape(cmd) == (RS.Holding, {RS.hasAgent: RS.WAMArm, RS.hasPatient: RS.PlasticBottle},
                          [(RS.WAMArm, RS.holds, RS.PlasticBottle),
                           (RS.PlasticBottle, RS.contains, RS.Water)])
    assert [(c.token, s.token) for c, s in cmd.contents] == [("plastic_bottle", "water")]
    assert [link.token for link in cmd.entities] == ["wam", "plastic_bottle", "water"]


@pytest.mark.parametrize("sentence, substance", [
    ("human pour cold_water from glass_cup to centric_bowl", RS.ColdWater),  # later vocabulary
    ("human pour water from glass_cup to centric_bowl", RS.Water),  # IROS vocabulary
])
def test_pour_roles_and_edges(linker, sentence, substance):
    assert shape(parse(sentence, linker)) == (
        RS.Pouring,
        {RS.hasAgent: RS.HumanHand, RS.hasPatient: substance, RS.hasSource: RS.GlassCup,
         RS.hasDestination: RS.CentricBowl},
        [(RS.HumanHand, RS.pours, substance), (substance, RS.pouredFrom, RS.GlassCup),
         (substance, RS.pouredInto, RS.CentricBowl)])


def test_pour_with_only_a_source_or_only_a_destination(linker):
    assert shape(parse("wam pour milk from milk_can", linker))[1] == {
        RS.hasAgent: RS.WAMArm, RS.hasPatient: RS.Milk, RS.hasSource: RS.MilkCan}
    assert shape(parse("wam pour rice to iron_pot", linker))[2] == [
        (RS.WAMArm, RS.pours, RS.Rice), (RS.Rice, RS.pouredInto, RS.IronPot)]


@pytest.mark.parametrize("sentence", ["wam empty_move", "wam move empty", "WAM  Move Empty"])
def test_empty_move_both_forms(linker, sentence):
    assert shape(parse(sentence, linker)) == (RS.EmptyMoving, {RS.hasAgent: RS.WAMArm}, [])


@pytest.mark.parametrize("sentence", ["human point glass_cup", "human point to glass_cup",
                                      "human point at glass_cup"])
def test_pointing(linker, sentence):
    assert shape(parse(sentence, linker)) == (
        RS.Pointing, {RS.hasAgent: RS.HumanHand, RS.hasPatient: RS.GlassCup},
        [(RS.HumanHand, RS.pointsAt, RS.GlassCup)])


def test_intending_an_object(linker):
    cmd = parse("human intend to centric_mug", linker)
    assert shape(cmd) == (RS.Intending, {RS.hasAgent: RS.HumanHand, RS.hasPatient: RS.CentricMug},
                          [(RS.HumanHand, RS.intends, RS.CentricMug)])
    assert cmd.intended is None


def test_intending_an_action_keeps_roles_not_the_edges_of_what_has_not_happened(linker):
    cmd = parse("human intend pour cold_water from glass_cup to centric_bowl", linker)
    assert cmd.intended.term == RS.Pouring
    assert shape(cmd) == (
        RS.Intending,
        {RS.hasAgent: RS.HumanHand, RS.hasPatient: RS.ColdWater, RS.hasSource: RS.GlassCup,
         RS.hasDestination: RS.CentricBowl},
        [(RS.HumanHand, RS.intends, RS.ColdWater)])
    cmd = parse("wam intend grasp plastic_bottle with water", linker)
    assert cmd.intended.term == RS.Grasping
    assert shape(cmd)[2] == [(RS.WAMArm, RS.intends, RS.PlasticBottle),
                             (RS.PlasticBottle, RS.contains, RS.Water)]


def test_none_with_and_without_agent(linker):
    assert shape(parse("none", linker)) == (RS.NoAction, {}, [])
    assert shape(parse("human none", linker)) == (RS.NoAction, {RS.hasAgent: RS.HumanHand}, [])


def test_action_typo_is_a_close_match(linker):
    cmd = parse("wam grap glass_cup", linker)
    assert cmd.action.term == RS.Grasping and cmd.action.method == "close"
    assert cmd.action.score == pytest.approx(8 / 9, abs=1e-4)


def test_unknown_entity_is_kept_with_no_term(linker):
    cmd = parse("human grasp flying_saucer", linker)
    assert [link.token for link in cmd.unknown] == ["flying_saucer"]
    assert cmd.roles[RS.hasPatient].term is None


@pytest.mark.parametrize("sentence, message", [
    ("wam pour from glass_cup", "word 3 'from': expected a substance after 'pour'"),
    ("wam grasp", "word 3 (end of sentence): expected an object after 'grasp'"),
    ("wam", "word 2 (end of sentence): expected an action"),
    ("wam jump glass_cup", "word 2 'jump': expected an action"),
    ("to glass_cup", "word 1 'to': expected a manipulator"),
    ("none grasp", "word 2 'grasp': expected nothing after 'none'"),
    ("wam grasp glass_cup glass_mug", "word 4 'glass_mug': expected 'with' or the end"),
    ("wam pour water to glass_cup from glass_mug", "word 6 'from': expected 'from', 'to' or the end"),
    ("wam hold bottle with", "word 5 (end of sentence): expected a substance after 'with'"),
    ("wam empty_move glass_cup", "word 3 'glass_cup': expected the end of the sentence"),
    ("", "empty sentence"),
    ("wam grasp glass<cup", "word 3 'glass<cup': '<' cannot be part of an entity name"),
])
def test_parse_errors_name_word_and_position(linker, sentence, message):
    with pytest.raises(ParseError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        parse(sentence, linker)


def test_command_graph_is_the_contract_data_model(linker):
    cmd = parse("wam pour cold_water from glass_cup to centric_bowl", linker)
    expected = Graph().parse(format="turtle", data="""
        @prefix rs: <https://w3id.org/rsk/onto#> . @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
        @prefix e: <urn:rsk:run:x/entity/> .
        <urn:rsk:run:x/clip/3/event> a rs:Pouring ; rs:hasAgent e:wam ; rs:hasPatient e:cold_water ;
            rs:hasSource e:glass_cup ; rs:hasDestination e:centric_bowl .
        e:wam rs:pours e:cold_water ; a rs:WAMArm ; rdfs:label "wam" .
        e:cold_water rs:pouredFrom e:glass_cup ; rs:pouredInto e:centric_bowl ;
            a rs:ColdWater ; rdfs:label "cold_water" .
        e:glass_cup a rs:GlassCup ; rdfs:label "glass_cup" .
        e:centric_bowl a rs:CentricBowl ; rdfs:label "centric_bowl" .
    """)
    from rdflib import URIRef
    got = command_graph(cmd, "urn:rsk:run:x/", URIRef("urn:rsk:run:x/clip/3/event"))
    assert isomorphic(got, expected)


def test_close_and_unknown_links_carry_their_score(linker):
    cmd = parse("human grasp centric_mugg with flying_saucer", linker)
    expected = Graph().parse(format="turtle", data="""
        @prefix rs: <https://w3id.org/rsk/onto#> . @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
        @prefix xsd: <http://www.w3.org/2001/XMLSchema#> . @prefix e: <urn:rsk:parse/entity/> .
        <urn:rsk:parse/event> a rs:Grasping ; rs:hasAgent e:human ; rs:hasPatient e:centric_mugg .
        e:human a rs:HumanHand ; rdfs:label "human" ; rs:grasps e:centric_mugg .
        e:centric_mugg a rs:CentricMug ; rdfs:label "centric_mugg" ; rs:linkScore "0.9565"^^xsd:double ;
            rs:contains e:flying_saucer .
        e:flying_saucer rdfs:label "flying_saucer" ; rs:linkScore "0.6087"^^xsd:double .
    """)
    assert isomorphic(command_graph(cmd), expected)


def test_with_knowledge_is_the_union_of_s_and_every_g_e(linker):
    cmd = parse("wam grasp glass_cup", linker)
    assert knowledge_terms(cmd) == (RS.Grasping, RS.WAMArm, RS.GlassCup)
    graph = sentence_graph(cmd, load_graph(None), with_knowledge=True)
    expected = set(command_graph(cmd))
    for term in knowledge_terms(cmd):
        expected |= entity_triples(term)
    assert set(graph) == expected


def test_parse_against_a_foreign_ontology(authors_owl):
    linker = Linker(load_graph(authors_owl))
    cmd = parse("wam_arm grasp glass_cup", linker)
    assert cmd.action.term == RS.Grasping  # grammar words fall back to rs: action classes
    assert cmd.roles[RS.hasPatient].term.endswith("object_onto#GlassCup")


@pytest.mark.parametrize("sentence, agent, patient", [
    ("robot grasp bottle", RS.RobotArm, RS.Bottle),            # an arm whose make cannot be told
    ("robot_arm release iron_pot", RS.RobotArm, RS.IronPot),
    ("franka grasp plastic_bottle", RS.FrankaArm, RS.PlasticBottle),
    ("xarm7 hold hard_water_kettle", RS.XArm, RS.HardWaterKettle),
    ("ur_arm move centric_mug", RS.URArm, RS.CentricMug),
    ("kinova grasp cup", RS.KinovaArm, RS.Cup),
    ("wam hold container", RS.WAMArm, RS.Container),
    ("human grasp teapot", RS.HumanHand, RS.Teapot),
    ("robot move lid", RS.RobotArm, RS.Lid),
    ("human release kettle", RS.HumanHand, RS.WaterKettle),
])
def test_open_world_words_parse_and_link_exactly(linker, sentence, agent, patient):
    cmd = parse(sentence, linker)
    assert (cmd.roles[RS.hasAgent].term, cmd.roles[RS.hasPatient].term) == (agent, patient)
    assert all(link.method == "exact" for link in (cmd.action, *cmd.entities))


def test_generic_words_in_a_pour(linker):
    cmd = parse("robot pour water from water_bottle to coffee_mug", linker)
    assert shape(cmd)[1] == {RS.hasAgent: RS.RobotArm, RS.hasPatient: RS.Water,
                             RS.hasSource: RS.WaterBottle, RS.hasDestination: RS.CoffeeMug}


def test_every_real_clip_label_parses_with_exact_links(linker):
    """The commands of ../shared/realvideo/labels.jsonl (arms franka, xarm7, ur_arm, robot_arm)."""
    import json

    from ...conftest import SHARED

    labels = SHARED / "realvideo" / "labels.jsonl"
    if not labels.exists():
        pytest.skip(f"{labels} not present (../shared is only beside rsk's own checkout)")
    commands = {segment["command"] for line in labels.read_text().splitlines() if line.strip()
                for segment in json.loads(line)["segments"]}
    assert len(commands) > 10
    for sentence in sorted(commands):
        cmd = parse(sentence, linker)
        assert cmd.unknown == () and all(link.method == "exact" for link in cmd.entities), sentence
        assert RS.Manipulator in ancestors(cmd.roles[RS.hasAgent].term, linker.graph), sentence
