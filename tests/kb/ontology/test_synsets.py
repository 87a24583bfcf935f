"""WordNet 3.0 synsets of the ontology: read from the OWL graph, checked against ImageNet-1k, WordNet
and docs/ontology.md, and changed by editing the ontology alone."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from rdflib import OWL, RDF, SKOS, Graph, URIRef

from rsk.captioner.imagenet import imagenet_classes
from rsk.kb import resources
from rsk.kb.ontology.knowledge import load_graph
from rsk.kb.ontology.linking import local_name
from rsk.kb.ontology.synsets import WN30, SynsetMatch, ancestors, synset_iri, synset_matches, wnid
from rsk.kb.ontology.terms import RS

from ...conftest import ROOT

DOC = ROOT / "docs" / "ontology.md"
WORDNET_NOUNS = Path("/usr/share/wordnet/data.noun")  # Debian's wordnet-base (WordNet 3.0)
IMAGENET = {c.wnid: c for c in imagenet_classes()}


@pytest.fixture(scope="module")
def onto() -> Graph:
    return load_graph(None)


def table(title: str) -> str:
    """The body rows of the first table after a heading of docs/ontology.md."""
    lines = DOC.read_text()[DOC.read_text().index(title):].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| ---")) + 1
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append(line)
    return "\n".join(rows)


def documented_synsets() -> dict[str, str]:
    """offset -> lemma, from the docs' table of WordNet synsets that are not ImageNet-1k classes."""
    rows = re.findall(r"^\| `(\d{8})-n` \| ([^:|]+):", table("### WordNet synsets that are not ImageNet"), re.M)
    return dict(rows)


def kinds(matches) -> set[tuple[str, str]]:
    return {(local_name(m.term), m.kind) for m in matches}


def test_ids_and_iris():
    iri = URIRef(WN30 + "04557648-n")
    assert synset_iri("n04557648") == synset_iri("04557648-n") == synset_iri("04557648") == iri
    assert wnid(iri) == "n04557648"
    assert wnid("http://example.org/04557648-n") is None and wnid(RS.Bottle) is None
    with pytest.raises(ValueError, match="n04557648"):
        synset_iri("water bottle")


def test_what_imagenet_classes_stand_for(onto):
    matches = synset_matches(onto)
    assert kinds(matches["n04557648"]) == {("WaterBottle", "exact"), ("PlasticBottle", "close"),
                                           ("HardBottle", "close")}
    assert matches["n04557648"][0] == SynsetMatch(RS.WaterBottle, "exact", synset_iri("n04557648"))
    assert kinds(matches["n03063599"]) == {("CoffeeMug", "exact"), ("CentricMug", "close")}
    assert kinds(matches["n04398044"]) == {("Teapot", "exact")}
    assert kinds(matches["n07930864"]) == {("Cup", "close")}  # ImageNet's 'cup' is WordNet's punch
    assert kinds(matches["n03764736"]) == {("MilkChurn", "exact")}  # not the dataset's milk_can carton
    assert "n03991062" not in matches  # ImageNet's 'pot' is a flowerpot


def test_exact_match_is_one_to_one(onto):
    exact = list(onto.subject_objects(SKOS.exactMatch))
    assert len({s for s, _ in exact}) == len(exact), "a class with two exact synsets"
    assert len({o for _, o in exact}) == len(exact), "a synset exact to two classes"


def test_every_synset_is_imagenet_or_documented(onto):
    documented = documented_synsets()
    mapped = {wnid(o) for p in (SKOS.exactMatch, SKOS.closeMatch) for o in onto.objects(None, p)}
    assert None not in mapped, "a match outside the WordNet 3.0 IRI scheme"
    outside = {w[1:] for w in mapped if w not in IMAGENET}
    assert outside == set(documented), "docs/ontology.md's table of non-ImageNet synsets is out of date"
    assert not {"n" + o for o in documented} & set(IMAGENET), "an ImageNet class listed as not one"


def test_every_object_class_has_a_synset_or_is_documented_without(onto):
    listed = set(re.findall(r"`(\w+)`", table("### Classes without a synset of their own")))
    without = set()
    for term in set(onto.subjects(RDF.type, OWL.Class)):
        if not str(term).startswith(str(RS)) or RS.PhysicalThing not in ancestors(term, onto):
            continue
        if (term, SKOS.exactMatch, None) not in onto and (term, SKOS.closeMatch, None) not in onto:
            without.add(local_name(term))
    assert without == listed


def test_offsets_are_the_wordnet_30_synsets_named():
    """Every mapped offset is in WordNet 3.0 with the lemma the docs or ImageNet give it."""
    if not WORDNET_NOUNS.exists():
        pytest.skip(f"{WORDNET_NOUNS} not present (apt-get install wordnet-base for WordNet 3.0)")
    first_lemma = {}
    with WORDNET_NOUNS.open(encoding="latin-1") as handle:
        for line in handle:
            if not line.startswith("  "):
                fields = line.split()
                first_lemma[fields[0]] = fields[4].replace("_", " ").lower()
    expected = {o: lemma.lower() for o, lemma in documented_synsets().items()}
    expected |= {w[1:]: IMAGENET[w].name.lower() for w in synset_matches() if w in IMAGENET}
    assert len(expected) == len(synset_matches())
    assert {o: first_lemma.get(o) for o in expected} == expected


def test_the_ontology_is_the_source_of_truth(tmp_path):
    """Editing a synset mapping in a copy of the OWL file changes what the synset stands for."""
    graph = Graph()
    with resources.ontology_file() as path:
        graph.parse(path, format="xml")
    water_bottle = synset_iri("n04557648")
    graph.remove((RS.WaterBottle, SKOS.exactMatch, water_bottle))
    graph.remove((RS.PlasticBottle, SKOS.closeMatch, water_bottle))
    graph.add((RS.PlasticBottle, SKOS.exactMatch, water_bottle))
    copy = tmp_path / "edited.owl"
    graph.serialize(copy, format="xml")
    edited = synset_matches(load_graph(copy))
    assert kinds(edited["n04557648"]) == {("PlasticBottle", "exact"), ("HardBottle", "close")}
    assert kinds(synset_matches()["n04557648"]) == {("WaterBottle", "exact"), ("PlasticBottle", "close"),
                                                    ("HardBottle", "close")}


def test_ancestors_follow_the_told_taxonomy_and_definitions(onto):
    assert ancestors(RS.WaterBottle, onto) == (RS.Bottle, RS.Container, RS.PhysicalObject, RS.PhysicalThing)
    assert ancestors(RS.Carton, onto)[0] == RS.Box  # Carton ≡ Box ⊓ ∃hasMaterial.Paper
    assert ancestors(RS.WoodenSpoon, onto)[:2] == (RS.Spoon, RS.KitchenUtensil)
    assert {RS.RobotArm, RS.Manipulator} <= set(ancestors(RS.FrankaArm, onto))
    assert {RS.Manipulator, RS.EndEffector} <= set(ancestors(RS.HumanHand, onto))
    assert RS.Container in ancestors(RS.Teapot, onto) and RS.Pot not in ancestors(RS.Teapot, onto)
    assert ancestors(RS.PhysicalThing, onto) == ()
