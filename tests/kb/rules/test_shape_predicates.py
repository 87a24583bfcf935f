"""What the shapes can read: `validate` leaves the other triples out of the engines' store (a recorded
hour carries a word sense per word and an expected next step per clip, which no bundled shape reads),
and keeps everything when that cannot be told."""
from __future__ import annotations

import json

import pytest
from rdflib import OWL, RDF, RDFS, Graph

from rsk.kb.ontology.index import Ontology
from rsk.kb.rules import shacl
from rsk.kb.rules.shacl import RS, bundled_ontology, load_shapes, shape_predicates, validate

from .test_commonsense_rules import recorded_run

HEAD = """@prefix sh: <http://www.w3.org/ns/shacl#> . @prefix rs: <https://w3id.org/rsk/onto#> .
@prefix rsh: <https://w3id.org/rsk/shapes#> . @prefix xsd: <http://www.w3.org/2001/XMLSchema#> .
rsh: sh:declare [ sh:prefix "rs" ; sh:namespace "https://w3id.org/rsk/onto#"^^xsd:anyURI ] .
"""


def sparql_shape(name: str, select: str, target: str = "rs:Clip", severity: str = "sh:Warning") -> str:
    return f"""rsh:{name} a sh:NodeShape ; sh:targetClass {target} ; sh:severity {severity} ;
  sh:sparql [ a sh:SPARQLConstraint ; sh:message "{name}" ; sh:prefixes rsh: ; sh:select \"\"\"{select}\"\"\" ] .
"""


def shapes_of(*bodies: str) -> Graph:
    return Graph().parse(data=HEAD + "".join(bodies), format="turtle")


@pytest.fixture(autouse=True)
def fresh(monkeypatch, tmp_path):
    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))
    shacl._READ.clear()


def test_the_bundled_shapes_read_neither_word_senses_nor_expectations():
    shapes = load_shapes() + shacl.signature_shapes(Ontology.of(bundled_ontology()))
    read = shape_predicates(shapes)
    for unread in (RS.hasWordSense, RS.senseWord, RS.denotes, RS.expectedNext, RS.tokenProbabilities):
        assert str(unread) not in read
    # named only inside the rules' SPARQL: the analysis reads the queries, not only the shapes' triples
    for inside in (RS.lastGraspIndex, RS.held, OWL.onProperty, OWL.someValuesFrom, RDFS.subClassOf):
        assert str(inside) in read
    assert str(RS.clipIndex) in read and str(RDF.type) in read


@pytest.mark.parametrize("select", [
    "SELECT $this WHERE { $this ?p ?o }",                       # a variable predicate reads anything
    "SELECT $this WHERE { $this !rs:inRun ?o }",                # so does a negated one
    "SELECT $this WHERE { $this rs:a/(!rs:b) ?o }",
    "SELECT $this WHERE { $this rs:a ?o . { SELECT ?o WHERE { ?o ?q ?z } } }",
    "SELECT $this WHERE { $this $PATH ?o }",                    # a constraint component's template
])
def test_a_query_that_may_read_any_predicate_keeps_everything(select):
    assert shape_predicates(shapes_of(sparql_shape("Any", select))) is None


def test_a_closed_shape_keeps_everything():
    closed = "rsh:C a sh:NodeShape ; sh:targetClass rs:Clip ; sh:closed true ; sh:property [ sh:path rs:clipIndex ] .\n"
    assert shape_predicates(shapes_of(closed)) is None


def test_paths_exists_and_optional_are_read():
    select = """SELECT $this WHERE { $this rs:a/rs:b* ?x . OPTIONAL { ?x ^rs:c|rs:d ?y }
      FILTER NOT EXISTS { ?y rs:e ?z } BIND (EXISTS { ?z rs:f ?w } AS ?q) }"""
    read = shape_predicates(shapes_of(sparql_shape("P", select)))
    assert {f"{RS}{x}" for x in "abcdef"} <= read
    assert f"{RS}g" not in read


def test_the_analysis_is_cached_and_a_damaged_cache_is_analysed_again(tmp_path):
    shapes = shapes_of(sparql_shape("P", "SELECT $this WHERE { $this rs:a ?x }"))
    first = shape_predicates(shapes)
    [cached] = list((tmp_path / "cache" / "shapes").glob("*.json"))
    assert json.loads(cached.read_text())["predicates"] == [f"{RS}a"]  # the query's; the shapes' own are read each time
    for damaged in ("{ not json", json.dumps({**json.loads(cached.read_text()), "predicates": [1, 2]})):
        cached.write_text(damaged)
        shacl._READ.clear()
        assert shape_predicates(shapes) == first
        assert json.loads(cached.read_text())["predicates"] == [f"{RS}a"]


def recorded_file(tmp_path, shapes=None):
    from rsk.kb.graph.sources import serialize

    store, _ = recorded_run(shapes or load_shapes())
    path = tmp_path / "run.trig"
    path.write_bytes(serialize(store, "trig"))
    return path


def lines(report):
    return [r.line() for r in report.results]


def test_a_shape_that_reads_word_senses_sees_them(tmp_path):
    """Word senses are left out only because no bundled shape reads them: a user's shape that does
    (a SPARQL path, a core path) finds what they say."""
    path = recorded_file(tmp_path)
    cup = sparql_shape("SaysGlassCup", """SELECT $this WHERE { $this rs:hasWordSense/rs:denotes rs:GlassCup }""")
    core = """rsh:SenseWord a sh:NodeShape ; sh:targetObjectsOf rs:hasWordSense ;
      sh:property [ sh:path rs:senseWord ; sh:maxLength 6 ; sh:severity sh:Info ] .\n"""
    report = validate(path, shapes=load_shapes() + shapes_of(cup, core))
    said = [r.clip_index for r in report.results if r.rule == "SaysGlassCup"]
    assert said == [0, 1, 2, 4, 7]  # the clips whose caption names glass_cup
    long_words = sorted({r.value for r in report.results if r.rule == "SenseWord"})
    assert long_words == ["cold_water", "empty_move", "glass_cup", "paper_cup", "plastic_bottle", "release"]


def test_leaving_triples_out_changes_no_result(tmp_path):
    """The bundled shapes on a recorded run give the same results with the unread triples left out as
    with every triple kept (a shape with a variable predicate keeps them all, and finds nothing)."""
    path = recorded_file(tmp_path)
    pruned = validate(path)
    keep_all = shapes_of(sparql_shape("Nothing", "SELECT $this WHERE { $this ?p $this }"))
    assert shape_predicates(load_shapes() + keep_all) is None
    whole = validate(path, shapes=load_shapes() + shacl.signature_shapes(Ontology.of(bundled_ontology())) + keep_all)
    assert lines(pruned) == lines(whole) and len(pruned.results) > 0
    variable = sparql_shape("Expects", "SELECT $this WHERE { $this ?p ?next . FILTER (?p = rs:expectedNext) }")
    expects = validate(path, shapes=load_shapes() + shapes_of(variable))
    assert len([r for r in expects.results if r.rule == "Expects"]) == 8  # each clip carries its expected next step


def test_prune_removes_every_unread_predicate_even_one_sparql_cannot_spell():
    import pyoxigraph as ox

    store = ox.Store()
    store.bulk_load(b'<urn:a> <urn:p> <urn:b> .\n<urn:a> <urn:q> "x" <urn:g> .\n<urn:a> <urn:k> "y" .\n',
                    ox.RdfFormat.N_QUADS)
    store.bulk_load(b'<urn:a> <urn:p q} ; DROP ALL ; {> <urn:b> .\n', ox.RdfFormat.N_QUADS, lenient=True)
    assert shacl.prune(store, frozenset({"urn:k"})) == 3
    assert [(q.predicate.value, q.object.value) for q in store] == [("urn:k", "y")]


def test_class_axioms_the_data_carries_are_kept_for_the_told_superclasses(tmp_path):
    """A graph may define its own classes: `prepare` gives `ex:MyCup ≡ rs:Cup ⊓ ...` its superclass
    rs:Cup from the data's own axioms, so a grasp of a MyCup meets `sh:class rs:PhysicalObject`."""
    from ._shacl_graphs import clip, trig

    mine = """@prefix rs: <https://w3id.org/rsk/onto#> . @prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix run: <urn:rsk:run:t/> .
<urn:ex#MyCup> a owl:Class ; owl:equivalentClass [ owl:intersectionOf ( rs:Cup
    [ a owl:Restriction ; owl:onProperty rs:hasMaterial ; owl:someValuesFrom rs:Glass ] ) ] .
"""
    path = tmp_path / "mine.trig"
    path.write_text(trig(clip(0, "grasping", "wam", "glass_cup")).replace("rs:GlassCup", "<urn:ex#MyCup>") + mine)
    assert "urn:ex#MyCup" in path.read_text()
    report = validate(path)
    keep_all = shapes_of(sparql_shape("Nothing", "SELECT $this WHERE { $this ?p $this }"))
    whole = validate(path, shapes=load_shapes() + shacl.signature_shapes(Ontology.of(bundled_ontology())) + keep_all)
    assert lines(report) == lines(whole)
    assert not [r for r in report.results if "PhysicalObject" in r.message or r.rule == "EventShape"]


def test_a_user_query_is_parsed_once_and_a_cached_one_not_again(tmp_path, monkeypatch):
    """Loading checks a user's sh:select parses; the analysis of what it reads reuses that parse, and
    a later load (another process: the memory is empty, rsk's cache is not) parses nothing."""
    import rdflib.plugins.sparql as sparql

    from rsk.errors import ShapesError

    calls = []
    real = sparql.prepareQuery
    monkeypatch.setattr(sparql, "prepareQuery", lambda text, *a, **k: calls.append(text) or real(text, *a, **k))
    path = tmp_path / "mine.ttl"
    path.write_text(HEAD + sparql_shape("Mine", "SELECT $this WHERE { $this rs:mine ?x }"))
    read = shape_predicates(load_shapes([path]))
    assert f"{RS}mine" in read and len(calls) == 1
    shacl._READ.clear()
    assert shape_predicates(load_shapes([path])) == read and len(calls) == 1
    bad = tmp_path / "bad.ttl"
    bad.write_text(HEAD + sparql_shape("Bad", "SELECT $this WHERE { $this rs:mine ?x "))
    for _ in range(2):  # a query that does not parse is reported every time, from the cache too
        shacl._READ.clear()
        with pytest.raises(ShapesError, match="Bad: sh:select is not valid SPARQL"):
            load_shapes([bad])
