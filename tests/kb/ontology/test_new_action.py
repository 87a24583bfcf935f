"""Adding an action by the recipe of docs/ontology.md, in a temporary copy of the generator: the
ontology's new class and signature row plus one grammar entry, and `cut` goes through parse, the
dynamic graph, validate and draw with nothing else changed."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rdflib import URIRef
from typer.testing import CliRunner

from rsk.cli.main import app
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.ontology import command
from rsk.kb.ontology.index import Ontology, load_graph
from rsk.kb.ontology.terms import RS
from rsk.kb.rules.shacl import signature_shapes, validate

from ...conftest import ROOT

RS_NS = str(RS)
CUTTING, CUTS = URIRef(RS_NS + "Cutting"), URIRef(RS_NS + "cuts")

# The recipe's two edits of tools/build_ontology.py (docs/ontology.md, "Adding an action").
CLASS_ANCHOR = "disjoint(Grasping, Releasing, Holding, Pouring, Moving, Pointing, Intending, NoAction)\n"
NEW_CLASS = '''
cuts = oprop("cuts", Manipulator, PhysicalObject, "cuts",
    "Binary command edge: the manipulator cuts the object (command 'cut').", parent=actsOn)
Cutting = cls("Cutting", Action, "cutting", "The agent cuts an object open (command 'cut').", tokens=["cut"])
sub(Cutting, some(hasAgent, Manipulator), only(hasPatient, PhysicalObject))
'''
ROW_ANCHOR = "    (Intending, intends, {}),\n"
NEW_ROW = "    (Cutting, cuts, {}),\n"


@pytest.fixture(scope="module")
def cut_ontology(tmp_path_factory) -> Path:
    """The generator copied, edited by the recipe, and run: the ontology file it writes."""
    root = tmp_path_factory.mktemp("copy")
    for folder in ("tools", "ontology/bridges", "kb/ontology"):
        (root / folder).mkdir(parents=True)
    source = (ROOT / "tools" / "build_ontology.py").read_text()
    assert source.count(CLASS_ANCHOR) == 1 and source.count(ROW_ANCHOR) == 1
    source = source.replace(CLASS_ANCHOR, CLASS_ANCHOR + NEW_CLASS).replace(ROW_ANCHOR, ROW_ANCHOR + NEW_ROW)
    (root / "tools" / "build_ontology.py").write_text(source)
    subprocess.run([sys.executable, str(root / "tools" / "build_ontology.py")], check=True, capture_output=True)
    assert "Cutting: URIRef" in (root / "kb" / "ontology" / "terms.py").read_text()
    return root / "ontology" / "robot_semantics.owl"


@pytest.fixture
def grammar(monkeypatch):
    """The recipe's grammar entry (kb/ontology/command.py), for this test only."""
    monkeypatch.setitem(command.GRAMMAR, "cut", "object")


def test_the_signature_is_read_from_the_new_ontology(cut_ontology):
    onto = Ontology.load(cut_ontology)
    cutting = onto.action_for_word("cut")
    assert cutting == CUTTING
    sig = onto.signature(cutting)
    assert (sig.agent_edge, sig.roles) == (CUTS, (RS.hasAgent, RS.hasPatient))
    assert CUTS in onto.command_edges()
    shapes = signature_shapes(onto)
    assert URIRef("https://w3id.org/rsk/shapes#CuttingHasAgentShape") in set(shapes.subjects())


def test_cut_goes_through_parse_graph_validate_and_draw(cut_ontology, grammar, tmp_path):
    runner = CliRunner()
    parsed = runner.invoke(app, ["parse", "human cut rice_bag", "--ontology", str(cut_ontology), "--emit", "json"])
    assert parsed.exit_code == 0, parsed.output
    data = json.loads(parsed.output)
    assert data["action"]["term"] == RS_NS + "Cutting"
    assert [(e["property"], e["object"]["token"]) for e in data["edges"]] == [(RS_NS + "cuts", "rice_bag")]

    ontology = load_graph(cut_ontology)
    dg = DynamicGraph(None, base="urn:rsk:run:cut/", ontology=ontology)
    for k, caption in enumerate(["human grasp rice_bag", "human cut rice_bag", "human release rice_bag"]):
        dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.9)
    saved = tmp_path / "run.nq"
    saved.write_bytes(dg.store.dump())  # N-Quads: the named graphs kept

    checked = runner.invoke(app, ["validate", str(saved), "--ontology", str(cut_ontology)])
    assert (checked.exit_code, checked.output) == (0, "conforms\n")
    # the new action's needs are checked: a cut nobody did breaks the ontology's Cutting ⊑ ∃hasAgent
    dg.store.update(f"DELETE WHERE {{ GRAPH ?g {{ <urn:rsk:run:cut/clip/1/event> <{RS.hasAgent}> ?a }} }}")
    report = validate(dg.store, ontology=ontology)
    assert [(r.clip_index, r.rule) for r in report.results] == [(1, "CuttingHasAgentShape")]

    drawn = runner.invoke(app, ["draw", str(saved), "-o", str(tmp_path / "run.dot")])
    assert drawn.exit_code == 0, drawn.output
    dot = (tmp_path / "run.dot").read_text()
    cut_edge = next(line for line in dot.splitlines() if 'label="cuts' in line)
    assert 'class="rsk_command"' in cut_edge  # drawn as a command edge: the run's G_e says so
    assert 'label="Cutting' in dot
