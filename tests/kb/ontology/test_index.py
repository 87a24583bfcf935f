"""The one Ontology index: hierarchy, labels, mappings and action signatures, and its JSON cache."""
from __future__ import annotations

import json

import pytest
from rdflib import Graph, Namespace, URIRef

from rsk.errors import OntologyLoadError
from rsk.kb.ontology import index
from rsk.kb.ontology.index import Ontology, cache_dir, load_graph
from rsk.kb.ontology.names import local_name
from rsk.kb.ontology.terms import RS

EX = Namespace("http://example.org/o#")
SMALL = """
@prefix owl: <http://www.w3.org/2002/07/owl#> . @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix skos: <http://www.w3.org/2004/02/skos/core#> . @prefix ex: <http://example.org/o#> .
ex:Container a owl:Class ; rdfs:label "container"@en .
ex:Cup a owl:Class ; rdfs:subClassOf ex:Container ; skos:altLabel "cup" ;
    skos:exactMatch <http://wordnet-rdf.princeton.edu/id/03147509-n> .
ex:Bottle a owl:Class ; rdfs:subClassOf ex:Container ; skos:closeMatch <http://example.org/other#Flask> .
ex:Glass a owl:Class .
ex:GlassCup a owl:Class ; rdfs:label "glass cup"@en ; owl:equivalentClass [ owl:intersectionOf ( ex:Cup
    [ a owl:Restriction ; owl:onProperty ex:madeOf ; owl:someValuesFrom ex:Glass ] ) ] .
ex:Mug a owl:Class ; owl:equivalentClass ex:Tasse ; rdfs:subClassOf ex:Container .
ex:Tasse a owl:Class .
ex:madeOf a owl:ObjectProperty .
"""


def forget() -> None:
    """Drop the indexes this process has read, as a new process starts without them."""
    index._LOADED.clear()
    index._STAT.clear()
    index._OF_GRAPH.clear()
    index._BUNDLED.clear()


@pytest.fixture(scope="module")
def small() -> Ontology:
    return Ontology.of(Graph().parse(data=SMALL, format="turtle"))


def test_told_hierarchy(small):
    assert small.parents(EX.GlassCup) == {EX.Cup}  # the named part of its definition
    assert small.ancestors(EX.GlassCup) == {EX.Cup, EX.Container}
    assert small.ancestors(EX.Tasse) == {EX.Mug, EX.Container}  # equivalence either way round
    assert small.descendants(EX.Container) == {EX.Cup, EX.Bottle, EX.GlassCup, EX.Mug, EX.Tasse}
    assert small.is_a(EX.GlassCup, EX.Container) and not small.is_a(EX.Container, EX.GlassCup)
    assert small.restrictions(EX.GlassCup) == ((EX.madeOf, "some", EX.Glass),)


def test_most_specific_common_ancestor(small):
    assert small.common_ancestor(EX.GlassCup, EX.Cup) == EX.Cup
    assert small.common_ancestor(EX.GlassCup, EX.Bottle) == EX.Container
    assert small.common_ancestor(EX.GlassCup, EX.Glass) is None
    onto = Ontology.load()
    assert onto.common_ancestor(RS.GlassCup, RS.PaperCup) == RS.Cup
    assert onto.common_ancestor(RS.WAMArm, RS.HumanHand) == RS.Manipulator


def test_classes_by_label_and_mappings(small):
    assert small.classes_labelled("Glass_Cup") == {EX.GlassCup}
    assert small.classes_labelled("cup") == {EX.Cup}  # an altLabel
    assert small.classes_labelled("teapot") == frozenset()
    assert small.mappings(EX.Cup) == (("exact", URIRef("http://wordnet-rdf.princeton.edu/id/03147509-n")),)
    assert small.mappings(EX.Bottle) == (("close", URIRef("http://example.org/other#Flask")),)


def test_action_signatures_come_from_the_ontology():
    onto = Ontology.load()
    pour = onto.signature(RS.Pouring)
    assert pour.words == ("pour",) and pour.agent_edge == RS.pours
    assert pour.roles == (RS.hasAgent, RS.hasPatient, RS.hasSource, RS.hasDestination)
    assert dict(pour.role_edges) == {RS.hasSource: RS.pouredFrom, RS.hasDestination: RS.pouredInto}
    assert dict(pour.required)[RS.hasSource] == RS.Container
    assert onto.signature(RS.NoAction).agent_edge is None
    assert onto.signature(RS.GlassCup) is None  # not an action
    assert onto.action_for_word("grasp") == RS.Grasping
    assert onto.role_words() == {"from": RS.hasSource, "to": RS.hasDestination}
    assert {RS.grasps, RS.pours, RS.intends} <= onto.command_edges()


def test_one_local_name():
    assert local_name("https://w3id.org/rsk/onto#GlassCup") == "GlassCup"
    assert local_name("urn:rsk:run:t/entity/wam") == "wam"
    assert local_name("urn:x:S") == "S"
    assert local_name("https://w3id.org/rsk/onto#") == "onto"


def test_the_index_is_cached_as_json_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "o.ttl"
    path.write_text(SMALL)
    built = Ontology.load(path)
    assert built._graph is not None  # parsed and indexed
    [cached] = cache_dir().glob("*.json")
    assert json.loads(cached.read_text())["index"] == built._data
    forget()  # as in a new process: the JSON answers, the file is not parsed
    again = Ontology.load(path)
    assert again._graph is None and again.ancestors(EX.GlassCup) == built.ancestors(EX.GlassCup)
    assert again.graph is load_graph(path)  # parsed when something needs the axioms
    path.write_text(SMALL + "ex:Flask a owl:Class ; rdfs:subClassOf ex:Bottle .\n")  # new content
    assert Ontology.load(path).ancestors(EX.Flask) == {EX.Bottle, EX.Container}
    assert len(list(cache_dir().glob("*.json"))) == 2


def test_a_damaged_or_unwritable_cache_only_costs_time(tmp_path, monkeypatch):
    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "o.ttl"
    path.write_text(SMALL)
    Ontology.load(path)
    [cached] = cache_dir().glob("*.json")
    cached.write_text("{not json")
    forget()
    assert Ontology.load(path).ancestors(EX.Cup) == {EX.Container}
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("RSK_CACHE_DIR", str(blocker))  # a cache "directory" that cannot be made
    forget()
    assert Ontology.load(path).ancestors(EX.Cup) == {EX.Container}


def test_unreadable_ontology(tmp_path):
    with pytest.raises(OntologyLoadError, match="cannot read ontology"):
        Ontology.load(tmp_path / "missing.owl")


def test_a_files_graph_has_the_files_index():
    graph = load_graph(None)
    onto = Ontology.of(graph)
    assert onto is Ontology.load() and onto.path is not None  # so HermiT's report for the file is found


def test_the_judge_and_the_synsets_read_the_one_hierarchy():
    """A class defined only by an intersection or an equivalence sits where the index puts it,
    for the judge of real clips and the synset lineage of grounding alike."""
    from rsk.kb.evaluation.judge import Taxonomy
    from rsk.kb.ontology.synsets import WN30, synset_matches

    graph = Graph().parse(data=SMALL + f"ex:Cup skos:closeMatch <{WN30}07930864-n> .\n"
                          f"ex:GlassCup skos:exactMatch <{WN30}03443371-n> .\n", format="turtle")
    taxonomy = Taxonomy(graph)
    assert taxonomy.ancestors(EX.GlassCup) == {EX.GlassCup, EX.Cup, EX.Container}
    assert taxonomy.ancestors(EX.Tasse) == {EX.Tasse, EX.Mug, EX.Container}
    matches = synset_matches(graph)
    assert [(m.term, m.kind) for m in matches["n03443371"]] == [(EX.GlassCup, "exact")]
    assert [(m.term, m.kind) for m in matches["n07930864"]] == [(EX.Cup, "close")]
    assert "03147509" not in "".join(matches)  # not a WordNet 3.0 IRI: no synset


# Reading the class hierarchy or the skos mappings of a whole graph builds an index of its own.
WHOLE_GRAPH_READS = {"subClassOf", "equivalentClass", "exactMatch", "closeMatch"}
ALLOWED = {
    "kb/ontology/index.py",  # the index itself
    "kb/ontology/stats.py",  # the OWL 2 profile of every axiom, not a hierarchy
}


def test_no_module_builds_a_hierarchy_index_of_its_own():
    import ast

    from ...conftest import ROOT

    found = []
    for path in sorted((ROOT / "kb").rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel in ALLOWED:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            names = {a.attr for a in node.args if isinstance(a, ast.Attribute)}
            if node.func.attr in ("transitive_objects", "transitive_subjects", "transitive_closure"):
                found.append(f"{rel}:{node.lineno}: {node.func.attr}")
            elif node.func.attr == "subject_objects" and names & WHOLE_GRAPH_READS:
                found.append(f"{rel}:{node.lineno}: subject_objects({', '.join(sorted(names))})")
    assert found == [], "use rsk.kb.ontology.index.Ontology (ancestors, descendants, mapped): " + "; ".join(found)


def test_a_files_triples_are_cached_as_json_by_content(tmp_path, monkeypatch):
    from rdflib.compare import isomorphic

    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "o.ttl"
    path.write_text(SMALL)
    parsed = load_graph(path)
    [cached] = (cache_dir() / "triples").glob("*.json")
    index._load.cache_clear()  # as in a new process
    path.write_text(SMALL + "# the same triples, other bytes\n")
    assert not isomorphic(load_graph(path), Graph()) and len(list((cache_dir() / "triples").glob("*.json"))) == 2
    path.write_text(SMALL)
    cached.unlink()
    index._load.cache_clear()
    again = load_graph(path)  # parsed again, and cached again
    assert again is not parsed and isomorphic(again, parsed)
    assert set(again.namespaces()) == set(parsed.namespaces())
    index._load.cache_clear()
    from_cache = load_graph(path)
    assert isomorphic(from_cache, parsed) and set(from_cache.namespaces()) == set(parsed.namespaces())
    assert Ontology.of(from_cache).ancestors(EX.GlassCup) == {EX.Cup, EX.Container}
    cached.write_text("{not json")  # damaged: parsed again
    index._load.cache_clear()
    assert isomorphic(load_graph(path), parsed)


def test_the_bundled_ontology_from_the_triple_cache_equals_the_parse(tmp_path, monkeypatch):
    from rdflib.compare import isomorphic

    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))
    index._load.cache_clear()
    parsed = load_graph(None)
    index._load.cache_clear()
    cached = load_graph(None)
    index._load.cache_clear()
    assert cached is not parsed and len(cached) == len(parsed) > 2000
    assert isomorphic(cached, parsed) and set(cached.namespaces()) == set(parsed.namespaces())
