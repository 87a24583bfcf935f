"""`rsk parse` and `rsk query` through the CLI: exit codes, messages, every output format."""
from __future__ import annotations

import json

import pytest
from rdflib import Graph
from rdflib.compare import isomorphic
from typer.testing import CliRunner

from rsk.cli.main import app
from rsk.kb.ontology.command import command_graph, parse
from rsk.kb.ontology.terms import RS
from rsk.kb.ontology.knowledge import entity_rdf

runner = CliRunner()
POUR = "human pour cold_water from glass_cup to centric_bowl"


def run(*args: str):
    return runner.invoke(app, list(args))


def test_parse_text_lists_links_and_triples():
    result = run("parse", POUR)
    assert result.exit_code == 0, result.output
    assert "cold_water    rs:ColdWater" in result.output
    assert "entity:human rs:pours entity:cold_water ." in result.output


def test_parse_ttl_is_the_command_graph():
    result = run("parse", POUR, "--emit", "ttl")
    assert result.exit_code == 0
    assert isomorphic(Graph().parse(data=result.output, format="turtle"), command_graph(parse(POUR)))


def test_parse_with_knowledge_adds_g_e():
    plain = Graph().parse(data=run("parse", "wam grasp glass_cup", "--emit", "ttl").output, format="turtle")
    result = run("parse", "wam grasp glass_cup", "--emit", "ttl", "--with-knowledge")
    full = Graph().parse(data=result.output, format="turtle")
    assert len(full) > len(plain)
    g_e = entity_rdf(RS.GlassCup)
    assert (RS.GlassCup, None, None) in full and len(full) >= len(plain) + len(g_e) - 2


def test_parse_json():
    result = run("parse", "wam hold plastic_bottle with water", "--emit", "json")
    data = json.loads(result.output)
    assert data["action"]["term"] == str(RS.Holding)
    assert data["edges"][1]["property"] == str(RS.contains)


def test_parse_error_names_word_and_position():
    result = run("parse", "wam pour from glass_cup")
    assert result.exit_code == 1
    assert "rsk: error: word 3 'from': expected a substance after 'pour'" in result.output


def test_parse_unknown_word_writes_output_then_exits_1(tmp_path):
    out = tmp_path / "s.ttl"
    result = run("parse", "human grasp flying_saucer", "--emit", "ttl", "-o", str(out))
    assert result.exit_code == 1
    assert "unknown entity 'flying_saucer'" in result.output
    assert (None, RS.linkScore, None) in Graph().parse(out)


def test_parse_on_the_authors_ontology(authors_owl):
    result = run("parse", "wam_arm grasp centric_mug", "--ontology", str(authors_owl), "--emit", "json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["roles"][str(RS.hasPatient)]["term"].endswith("#CentricMug")


@pytest.mark.parametrize("entity", ["centric_mug", "centric mug", "rs:CentricMug", "CentricMug"])
def test_query_accepts_token_label_curie_and_name(entity):
    result = run("query", entity, "--depth", "1")
    assert result.exit_code == 0, result.output
    assert "CentricMug  hasMaterial some" in result.output
    assert "exact match" in result.output


def test_query_typo_shows_close_match_score():
    result = run("query", "centric_mugg", "--depth", "1")
    assert result.exit_code == 0
    assert "centric_mugg -> https://w3id.org/rsk/onto#CentricMug (close match, score 0.96)" in result.output


def test_query_unknown_exits_1():
    result = run("query", "flying_saucer")
    assert result.exit_code == 1
    assert "rsk: error: unknown entity 'flying_saucer'" in result.output


def test_query_ttl_json_dot():
    ttl = run("query", "cold_water", "--emit", "ttl", "--depth", "2")
    assert isomorphic(Graph().parse(data=ttl.output, format="turtle"), entity_rdf(RS.ColdWater, depth=2))
    data = json.loads(run("query", "cold_water", "--emit", "json").output)
    assert data["link"]["method"] == "exact" and any(e["quantifier"] == "some" for e in data["edges"])
    assert run("query", "cold_water", "--emit", "dot").output.startswith("digraph")


def test_query_svg_through_graphviz(tmp_path):
    out = tmp_path / "mug.svg"
    result = run("query", "centric_mug", "--emit", "svg", "-o", str(out))
    assert result.exit_code == 0, result.output
    assert "<svg" in out.read_text() and "hasMaterial some" in out.read_text()


def test_query_without_graphviz_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    result = run("query", "centric_mug", "--emit", "png", "-o", str(tmp_path / "x.png"))
    assert result.exit_code == 3
    assert "apt-get install graphviz" in result.output and not (tmp_path / "x.png").exists()


def test_query_bad_depth_and_bad_ontology(tmp_path):
    assert run("query", "centric_mug", "--depth", "0").exit_code == 2
    bad = tmp_path / "bad.ttl"
    bad.write_text("@prefix : <x> .\n:a :b \n")
    result = run("query", "centric_mug", "--ontology", str(bad))
    assert result.exit_code == 3 and "bad.ttl" in result.output


def test_query_authors_ontology(authors_owl):
    result = run("query", "glass_cup", "--ontology", str(authors_owl), "--depth", "1")
    assert result.exit_code == 0
    assert "GlassCup  hasMaterial some" in result.output


@pytest.mark.java
@pytest.mark.slow
def test_query_inferred_marks_hermit_edges():
    result = run("query", "plastic_bottle", "--depth", "1", "--inferred", "--emit", "json")
    assert result.exit_code == 0, result.output
    edges = json.loads(result.output)["edges"]
    told = [e for e in edges if not e["inferred"]]
    inferred = [e for e in edges if e["inferred"]]
    assert inferred and all(e["kind"] == "subClassOf" for e in inferred)
    assert {e["target"] for e in inferred}.isdisjoint({e["target"] for e in told if e["kind"] == "subClassOf"})


def test_parse_json_with_knowledge_is_a_usage_error():
    result = run("parse", "wam grasp glass_cup", "--emit", "json", "--with-knowledge")
    assert result.exit_code == 2 and "--with-knowledge adds triples" in result.output
