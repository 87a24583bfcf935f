"""`rsk validate`: exit codes, the result lines, the report formats."""
from __future__ import annotations

import json

from rdflib import Graph
from typer.testing import CliRunner

from rsk.cli.main import app

from ..conftest import ROOT

runner = CliRunner()
EXAMPLE = str(ROOT / "examples" / "violations.trig")


def test_violations_exit_1_with_one_line_each():
    result = runner.invoke(app, ["validate", EXAMPLE])
    assert result.exit_code == 1, result.output
    assert ("[Violation] clip 10 (5.0–6.0 s, confidence 0.90): human pours cold_oil from oil_bottle, "
            "but oil_bottle was never grasped") in result.output
    assert result.output.strip().endswith("does not conform: 6 violations")


def test_conforming_graph_exits_0(tmp_path):
    good = tmp_path / "good.trig"
    text = (ROOT / "examples" / "violations.trig").read_text()
    good.write_text(text.split("<urn:rsk:run:example/clip/2> {")[0])  # clips 0-1: grasp, then pour
    result = runner.invoke(app, ["validate", str(good)])
    assert result.exit_code == 0, result.output
    assert result.output == "conforms\n"


def test_json_and_ttl_reports(tmp_path):
    result = runner.invoke(app, ["validate", EXAMPLE, "--emit", "json", "--engine", "turbo"])
    assert result.exit_code == 1
    data = json.loads(result.output)
    assert data["engine"] == "turbo" and len(data["results"]) == 6
    out = tmp_path / "report.ttl"
    result = runner.invoke(app, ["validate", EXAMPLE, "--emit", "ttl", "-o", str(out)])
    assert result.exit_code == 1
    g = Graph().parse(out)
    assert len(list(g.objects(None, g.namespace_manager.expand_curie("sh:result")))) == 6


def test_unloadable_source_exits_3(tmp_path):
    result = runner.invoke(app, ["validate", str(tmp_path / "missing.trig")])
    assert result.exit_code == 3
    assert "rsk: error:" in result.output and "missing.trig" in result.output


def test_bad_shapes_exit_3_with_file_and_line(tmp_path):
    bad = tmp_path / "shapes.ttl"
    bad.write_text("@prefix sh: <http://www.w3.org/ns/shacl#> .\n<a> a sh:NodeShape ;\n  sh:path .\n")
    result = runner.invoke(app, ["validate", EXAMPLE, "--shapes", str(bad)])
    assert result.exit_code == 3
    assert f"rsk: error: {bad}:3:" in result.output


def test_authors_ontology_fails_the_ontology_shapes(authors_owl):
    result = runner.invoke(app, ["validate", str(authors_owl)])
    assert result.exit_code == 1
    assert "a named class has no rdfs:label" in result.output


def test_help_states_exit_codes():
    result = runner.invoke(app, ["validate", "--help"])
    assert result.exit_code == 0 and "Exit codes" in result.output
