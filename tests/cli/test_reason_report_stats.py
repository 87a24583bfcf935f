"""`rsk reason`, `rsk report`, `rsk stats` through the CLI: exit codes, messages, formats."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from rdflib import Graph
from typer.testing import CliRunner

from rsk.cli.main import app
from rsk.kb import resources

runner = CliRunner()
PREFIXES = "@prefix rs: <https://w3id.org/rsk/onto#> .\n"


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))


def bundled_plus(tmp_path: Path, turtle: str) -> Path:
    graph = Graph()
    with resources.ontology_file() as path:
        graph.parse(path, format="xml")
    graph.parse(data=PREFIXES + turtle, format="turtle")
    out = tmp_path / "copy.owl"
    graph.serialize(out, format="xml")
    return out


@pytest.mark.java
def test_reason_bundled_then_cached():
    first = runner.invoke(app, ["reason", "--show-inferred"])
    assert first.exit_code == 0, first.output
    assert "consistent: yes (HermiT" in first.output
    assert "unsatisfiable classes: 0" in first.output
    assert "HotWater SubClassOf HotSubstance" in first.output
    second = runner.invoke(app, ["reason", "--emit", "json"])
    assert second.exit_code == 0
    data = json.loads(second.output)
    assert data["cached"] is True and data["consistent"] is True and data["ok"] is True
    assert ["https://w3id.org/rsk/onto#HotWater", "https://w3id.org/rsk/onto#HotSubstance"] in data["inferred"]


@pytest.mark.java
def test_reason_ours_with_the_soma_bridge():
    with resources.ontology_file() as ours, resources.bridge_file() as bridge:
        result = runner.invoke(app, ["reason", "--ontology", str(ours), "--ontology", str(bridge)])
    assert result.exit_code == 0, result.output
    assert "soma.owl" in result.output and "consistent: yes" in result.output


@pytest.mark.java
@pytest.mark.slow
def test_reason_inconsistent_copy_exits_1_and_names_the_cause(tmp_path):
    copy = bundled_plus(tmp_path, "rs:labPaperCup a rs:PaperCup ; rs:contains rs:boilingWater . "
                                  "rs:boilingWater a rs:BurningHotWater .")
    result = runner.invoke(app, ["reason", "--ontology", str(copy)])
    assert result.exit_code == 1, result.output
    assert "consistent: no" in result.output
    assert "offending individuals: labPaperCup, boilingWater" in result.output or \
        "offending individuals: boilingWater, labPaperCup" in result.output
    assert "labPaperCup type PaperCup" in result.output


@pytest.mark.java
@pytest.mark.slow
def test_reason_unsatisfiable_class_exits_1(tmp_path):
    copy = bundled_plus(tmp_path, "rs:Impossible a <http://www.w3.org/2002/07/owl#Class> ; "
                                  "<http://www.w3.org/2000/01/rdf-schema#subClassOf> rs:PlasticBottle, rs:HardBottle .")
    result = runner.invoke(app, ["reason", "--ontology", str(copy)])
    assert result.exit_code == 1, result.output
    assert "unsatisfiable classes: 1" in result.output and "Impossible" in result.output


def test_reason_missing_file_exits_3(tmp_path):
    result = runner.invoke(app, ["reason", "--ontology", str(tmp_path / "nope.owl")])
    assert result.exit_code == 3
    assert "rsk: error:" in result.output and "nope.owl: no such file" in result.output


def test_reason_syntax_error_exits_3_with_line(tmp_path):
    bad = tmp_path / "bad.owl"
    bad.write_text('<?xml version="1.0"?>\n<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">\n'
                   "  <rdf:Description <oops/>\n</rdf:RDF>\n")
    result = runner.invoke(app, ["reason", "--ontology", str(bad)])
    assert result.exit_code == 3
    assert "bad.owl:3:" in result.output and "not well-formed RDF/XML" in result.output


def test_reason_without_java_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setenv("RSK_JAVA", str(tmp_path / "missing-java"))
    result = runner.invoke(app, ["reason", "--no-cache"])
    assert result.exit_code == 3
    assert "apt-get install -y default-jre-headless" in result.output


def test_reason_help_states_exit_codes():
    result = runner.invoke(app, ["reason", "--help"])
    assert result.exit_code == 0 and "Exit codes" in result.output


def test_report_bundled_is_clean():
    result = runner.invoke(app, ["report", "--fail-on", "warn"])
    assert result.exit_code == 0, result.output
    assert "0 errors, 0 warnings" in result.output


def test_report_authors_file_fails_with_errors(authors_owl):
    result = runner.invoke(app, ["report", "--ontology", str(authors_owl), "--emit", "tsv"])
    assert result.exit_code == 1
    rows = [line.split("\t") for line in result.output.strip().splitlines()]
    assert rows[0] == ["Level", "Rule Name", "Subject", "Message"]
    checks = {row[1] for row in rows[1:]}
    assert {"missing_label", "missing_comment", "missing_ontology_title", "missing_ontology_license"} <= checks


def test_report_fail_on_levels(tmp_path):
    onto = tmp_path / "warn_only.ttl"
    onto.write_text("""@prefix owl: <http://www.w3.org/2002/07/owl#> . @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix dcterms: <http://purl.org/dc/terms/> . @prefix ex: <http://example.org/x#> .
<http://example.org/x> a owl:Ontology ; dcterms:title "x" ; dcterms:description "x" ; dcterms:license <http://example.org/l> ;
    owl:versionIRI <http://example.org/x/1> .
ex:A a owl:Class ; rdfs:label "a" .
""")
    assert runner.invoke(app, ["report", "--ontology", str(onto)]).exit_code == 0
    result = runner.invoke(app, ["report", "--ontology", str(onto), "--fail-on", "warn", "--emit", "json"])
    assert result.exit_code == 1
    problems = json.loads(result.output)["problems"]
    assert [(p["severity"], p["check"]) for p in problems] == [("warn", "missing_comment"), ("info", "missing_superclass")]


def test_report_missing_file_exits_3(tmp_path):
    result = runner.invoke(app, ["report", "--ontology", str(tmp_path / "absent.owl")])
    assert result.exit_code == 3 and "rsk: error:" in result.output


def test_stats_text_and_json():
    text = runner.invoke(app, ["stats"])
    assert text.exit_code == 0
    assert "OWL 2 profile: DL" in text.output and "not EL:" in text.output
    data = json.loads(runner.invoke(app, ["stats", "--emit", "json"]).output)
    assert data["classes"] >= 65 and data["individuals"] >= 30 and data["object_properties"] >= 14
    assert data["restrictions"]["some"] > 0 and data["restrictions"]["only"] > 0


def test_stats_authors_file(authors_owl):
    data = json.loads(runner.invoke(app, ["stats", "--ontology", str(authors_owl), "--emit", "json"]).output)
    # the facts measured in ../shared/reference/README.md
    assert (data["classes"], data["object_properties"], data["data_properties"], data["individuals"]) == (65, 10, 0, 22)
    assert data["restrictions"] == {"only": 1, "some": 112}
    assert data["axioms"]["EquivalentClasses"] == 27 and data["axioms"]["DisjointClasses"] == 18


@pytest.mark.java
def test_console_script_runs_reason_without_typer_or_owlready2_when_cached(tmp_path, capsys):
    import os
    import subprocess
    import sys

    from rsk.cli.launch import fast_path

    assert fast_path(["reason", "--emit", "json"]) == 0  # cold: HermiT runs
    cold = json.loads(capsys.readouterr().out)
    full = runner.invoke(app, ["reason", "--emit", "json"])  # the typer command, same library call
    assert full.exit_code == 0 and json.loads(full.output) == {**cold, "cached": True}
    probe = ("import sys; from rsk.cli.launch import fast_path; code = fast_path(['reason']); "
             "print(code, 'typer' in sys.modules, 'owlready2' in sys.modules, file=sys.stderr)")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=dict(os.environ))
    assert proc.stderr.split()[-3:] == ["0", "False", "False"], proc.stderr
    assert "consistent: yes (cached)" in proc.stdout


def test_console_script_reports_errors_like_the_cli(tmp_path, capsys):
    from rsk.cli.launch import fast_path

    assert fast_path(["reason", "--ontology", str(tmp_path / "absent.owl")]) == 3
    assert capsys.readouterr().err == f"rsk: error: {tmp_path / 'absent.owl'}: no such file (give the path of an OWL file)\n"


@pytest.mark.parametrize("argv", [["parse", "wam grasp glass_cup"], ["reason", "--help"], ["reason", "--no-cache"],
                                  ["reason", "--timeout", "0.5"], ["reason", "--emit", "ttl"], ["--debug", "reason"],
                                  ["reason", "--ontology"], ["reason", "--ontology", "--emit"]])
def test_console_script_leaves_everything_else_to_the_cli(argv):
    from rsk.cli.launch import fast_path

    assert fast_path(argv) is None
