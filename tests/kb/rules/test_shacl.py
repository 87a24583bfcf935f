"""rsk.kb.rules.shacl: the clip, event and ontology shapes on hand-written graphs, loading errors,
report rendering, and a graph built through rsk.kb.dynamic_graph."""
from __future__ import annotations

import json

import pytest
from rdflib import Dataset, Graph, URIRef

from rsk.errors import GraphLoadError, ShapesError
from rsk.kb.ontology.index import Ontology
from rsk.kb.resources import shapes_resources
from rsk.kb.rules.shacl import StreamValidator, load_ontology, load_shapes, signature_shapes, validate

from ._shacl_graphs import TBOX, clip, trig

ENGINES = ["auto", "turbo", "pyshacl"]  # core shapes are quick in pySHACL too


@pytest.fixture(scope="module")
def tbox() -> Graph:
    return Graph().parse(data=TBOX, format="turtle")


CORE = [str(r) for r in shapes_resources() if r.name in ("clip.ttl", "event.ttl")]


def core_shapes(tbox) -> Graph:
    """clip.ttl and event.ttl with the signature shapes of the test ontology's actions."""
    return load_shapes(CORE) + signature_shapes(Ontology.of(tbox))


def check(tbox, text, engine="auto", shapes=None):
    """Validate; pySHACL gets the core shapes only (its SPARQL rules take a second a graph)."""
    shapes = shapes or (core_shapes(tbox) if engine == "pyshacl" else None)
    return validate(Dataset().parse(data=text, format="trig"), ontology=tbox, engine=engine, shapes=shapes)


META = ("<urn:rsk:run:t/clip/0> a rs:Clip ; rs:clipIndex 0 ; rs:inRun run:run ; rs:startFrame 0 ; "
        "rs:endFrame 29 ; rs:startSeconds \"0.0\"^^xsd:double ; rs:endSeconds \"0.9667\"^^xsd:double ; "
        "rs:confidence \"0.9\"^^xsd:double ; prov:wasGeneratedBy run:run ; "
        "time:hasBeginning <urn:rsk:run:t/clip/0/begin> ; time:hasEnd <urn:rsk:run:t/clip/0/end> .\n")

CONFORMING = trig(clip(0, "grasping", "wam", "glass_cup", metadata=META),
                  clip(1, "holding", "wam", "glass_cup"),
                  clip(2, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl"),
                  clip(3, "pouring", "wam", "rice", "glass_cup", "centric_bowl"),
                  clip(4, "releasing", "wam", "glass_cup"))


@pytest.mark.parametrize("engine", ENGINES)
def test_hand_written_stream_conforms(tbox, engine):
    report = check(tbox, CONFORMING, engine)
    assert report.conforms and report.results == [], report.text()
    assert report.text() == "conforms\n"


def meta(**change) -> str:
    """The clip-0 metadata with one statement changed (value None drops it)."""
    text = META
    for prop, value in change.items():
        prop = prop.replace("__", ":")
        start = text.index(f"{prop} ")
        stop = text.index(" ;", start) if " ;" in text[start:] else text.index(" .", start)
        text = text[:start] + (f"{prop} {value}" if value is not None else "") + text[stop + (2 if value is None else 0):]
    return text


CLIP_CASES = {
    "start after end": (meta(rs__startSeconds='"2.0"^^xsd:double'), "ClipStartSeconds",
                        "a clip needs exactly one rs:startSeconds (xsd:double) not after its rs:endSeconds"),
    "frames out of order": (meta(rs__startFrame="40"), "ClipStartFrame",
                            "a clip needs exactly one rs:startFrame, a non-negative xsd:integer not after its rs:endFrame"),
    "no end frame": (meta(rs__endFrame=None), "ClipEndFrame",
                     "a clip needs exactly one rs:endFrame, a non-negative xsd:integer"),
    "confidence above one": (meta(rs__confidence='"1.3"^^xsd:double'), "ClipConfidence",
                             "a clip's rs:confidence is at most one xsd:double in [0, 1]"),
    "no provenance": (meta(prov__wasGeneratedBy=None), "ClipGeneratedBy",
                      "a clip needs its provenance: prov:wasGeneratedBy the run that captioned it"),
    "two beginnings": (meta(**{"time__hasBeginning": "<urn:rsk:run:t/clip/0/begin>, <urn:rsk:run:t/b2>"}),
                       "ClipBeginning", "a clip needs exactly one OWL-Time interval beginning (time:hasBeginning)"),
}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("case", list(CLIP_CASES), ids=lambda c: c.replace(" ", "-"))
def test_clip_metadata_shapes(tbox, case, engine):
    metadata, rule, message = CLIP_CASES[case]
    report = check(tbox, trig(clip(0, "grasping", "wam", "glass_cup", metadata=metadata)), engine)
    assert [(r.rule, r.message, r.clip_index) for r in report.results] == [(rule, message, 0)]
    assert report.results[0].line().startswith("[Violation] clip 0 (")
    assert f" s): {message}" in report.results[0].line()
    assert not report.conforms


EVENT_CASES = {
    "agent not a manipulator": (clip(0, "grasping", "glass_cup", "plastic_bottle"), "EventAgent",
                                "an event has at most one agent (rs:hasAgent), and it is a manipulator (rs:Manipulator)"),
    "two agents": (clip(0, "moving", "wam", "glass_cup").replace(
        "rs:hasAgent <urn:rsk:run:t/entity/wam> .",
        "rs:hasAgent <urn:rsk:run:t/entity/wam>, <urn:rsk:run:t/entity/human> .\n"
        "  <urn:rsk:run:t/entity/human> a rs:HumanHand ."), "EventAgent",
        "an event has at most one agent (rs:hasAgent), and it is a manipulator (rs:Manipulator)"),
    "grasp without agent": (clip(0, "grasping", None, "glass_cup"), "GraspingHasAgentShape",
                            "every Grasping needs a hasAgent that is a Manipulator "
                            "(the ontology: Grasping ⊑ ∃hasAgent.Manipulator)"),
    "pour of a container": (clip(0, "pouring", "wam", "paper_cup", "glass_cup", "centric_bowl"),
                            "PouringHasPatientShape", "every Pouring needs a hasPatient that is a Pourable "
                            "(the ontology: Pouring ⊑ ∃hasPatient.Pourable)"),
    "pour without source": (clip(0, "pouring", "wam", "cold_water", None, "centric_bowl"), "PouringHasSourceShape",
                            "every Pouring needs a hasSource that is a Container "
                            "(the ontology: Pouring ⊑ ∃hasSource.Container)"),
    "pour into water": (clip(0, "pouring", "wam", "cold_water", "glass_cup", "rice"), "PouringHasDestinationShape",
                        "every Pouring needs a hasDestination that is a Container "
                        "(the ontology: Pouring ⊑ ∃hasDestination.Container)"),
    "two sources": (clip(0, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl").replace(
        "rs:hasSource <urn:rsk:run:t/entity/glass_cup> .",
        "rs:hasSource <urn:rsk:run:t/entity/glass_cup>, <urn:rsk:run:t/entity/paper_cup> .\n"
        "  <urn:rsk:run:t/entity/paper_cup> a rs:PaperCup ."), "EventSource",
        "an event has at most one source (rs:hasSource)"),
    "entity of an unknown class": (clip(0, "moving", "wam", "teapot"), "EntityShape",
                                   "an entity must be typed with a class the ontology declares (an owl:Class)"),
    "event without action class": (clip(0, "moving", "wam", "glass_cup").replace("a rs:Moving ;", ""),
                                   "EventShape",
                                   "an event must be typed with an action class of the ontology (under rs:Event)"),
}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("case", list(EVENT_CASES), ids=lambda c: c.replace(" ", "-"))
def test_event_shapes(tbox, case, engine):
    text, rule, message = EVENT_CASES[case]
    report = check(tbox, trig(text), engine)
    assert (rule, message) in [(r.rule, r.message) for r in report.results]
    assert all(r.clip_index == 0 for r in report.results)
    assert not report.conforms


def test_engines_agree_on_core_shapes(tbox):
    text = trig(clip(0, "grasping", "glass_cup", "plastic_bottle"),
                clip(1, "pouring", "wam", "paper_cup", None, "rice"),
                clip(2, "moving", "human", "teapot", confidence=1.2))
    keyed = {e: sorted((r.focus, r.rule, r.message) for r in check(tbox, text, e, core_shapes(tbox)).results)
             for e in ENGINES}
    assert keyed["auto"] == keyed["turbo"] == keyed["pyshacl"]
    assert len(keyed["auto"]) >= 4


def test_bundled_ontology_passes_the_ontology_shapes():
    from rsk.kb.resources import ontology_file

    with ontology_file() as path:
        report = validate(load_ontology(path))
    assert report.conforms and report.results == [], report.text()


def test_authors_ontology_is_flagged(authors_owl):
    report = validate(str(authors_owl))
    assert not report.conforms
    rules = {r.rule for r in report.results}
    assert {"ClassLabelShape", "ClassCommentShape", "OntologyHeaderShape"} <= rules
    assert "[Violation] Cup: a named class has no rdfs:label" in report.text()


def test_bundled_ontology_types_a_real_stream():
    """Against the bundled ontology (no test TBox): the demo classes resolve, the rules apply."""
    text = trig(clip(0, "grasping", "wam", "glass_cup"),
                clip(1, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl"),
                clip(2, "releasing", "wam", "glass_cup"),
                clip(3, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl"),
                clip(4, "grasping", "wam", "centric_bowl"))
    report = validate(Dataset().parse(data=text, format="trig"))
    assert [r.rule for r in report.results] == ["PourSourceNotReleasedShape", "GraspableShape"]


def test_graph_built_by_the_dynamic_graph(tmp_path):
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    dg = DynamicGraph(None, base="urn:rsk:run:shacl-test/")
    sv = StreamValidator()
    streamed = []
    dg.on_clip.append(lambda w: streamed.extend(sv.check_write(w)))
    for k, caption in enumerate(["wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl",
                                 "wam release glass_cup", "wam release glass_cup", "none",
                                 "wam pour cold_water from glass_cup to centric_bowl"]):
        dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.9 - 0.1 * k)
    report = validate(dg.store)
    assert [(r.clip_index, r.rule) for r in report.results] == [(5, "PourSourceNotReleasedShape")]
    # a violation says how far the clip it rests on can be trusted: clip 5's confidence is 0.4
    assert report.results[0].line() == (
        "[Violation] clip 5 (2.5–3.5 s, confidence 0.40): wam pours cold_water from glass_cup, but released "
        "glass_cup in clip 3 and did not grasp it again")
    assert report.results[0].confidence == pytest.approx(0.4)
    assert json.loads(report.to_json())["results"][0]["confidence"] == pytest.approx(0.4)
    assert [(r.clip_index, r.message, r.confidence) for r in streamed] == \
        [(r.clip_index, r.message, r.confidence) for r in report.results]


def test_report_formats(tbox):
    report = check(tbox, trig(clip(0, "releasing", "human", "paper_cup")))
    data = json.loads(report.to_json())
    assert data["conforms"] is False and data["results"][0]["rule"] == "ReleaseAfterGraspShape"
    assert data["results"][0]["entities"] == ["human", "paper_cup"]
    g = report.graph()
    sh = "http://www.w3.org/ns/shacl#"
    assert len(list(g.subjects(URIRef(sh + "focusNode"), URIRef("urn:rsk:run:t/clip/0/event")))) == 1
    assert report.text().endswith("does not conform: 1 violation\n")


def test_bad_shapes_file_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.ttl"
    bad.write_text("@prefix sh: <http://www.w3.org/ns/shacl#> .\n\n<a> a sh:NodeShape ;\n  rs:oops 1 .\n")
    with pytest.raises(ShapesError, match=r"bad\.ttl:4: "):
        load_shapes([bad])


def test_shapes_file_without_shapes(tmp_path):
    empty = tmp_path / "none.ttl"
    empty.write_text("<a> <b> <c> .\n")
    with pytest.raises(ShapesError, match="no sh:NodeShape"):
        load_shapes([empty])


def test_shape_with_broken_sparql(tmp_path):
    bad = tmp_path / "sparql.ttl"
    bad.write_text('@prefix sh: <http://www.w3.org/ns/shacl#> .\n<urn:x:S> a sh:NodeShape ; '
                   'sh:targetNode <urn:x:n> ; sh:sparql [ sh:select "SELECT $this WHERE { $this ?p }" ] .\n')
    with pytest.raises(ShapesError, match="shape S: sh:select is not valid SPARQL"):
        load_shapes([bad])


def test_missing_and_broken_sources(tmp_path):
    with pytest.raises(GraphLoadError, match="no such file"):
        validate(tmp_path / "absent.trig")
    broken = tmp_path / "broken.trig"
    broken.write_text("<a> <b> .\n")
    with pytest.raises(GraphLoadError, match=r"broken\.trig:1"):
        validate(broken)


@pytest.mark.slow
def test_rdfs_inference_keeps_the_results():
    from ...conftest import ROOT

    example = ROOT / "examples" / "violations.trig"
    plain, inferred = validate(example), validate(example, inference="rdfs")
    assert inferred.engine == "turbo"  # the fast pass reads told data; inference goes to turbo
    assert [r.line() for r in inferred.results] == [r.line() for r in plain.results]
