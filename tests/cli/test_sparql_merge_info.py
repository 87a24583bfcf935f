"""`rsk sparql`, `rsk merge`, `rsk info` through the CLI: exit codes and messages."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rsk.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "examples" / "demo_graph.trig"
HUMAN = ROOT / "examples" / "demo_human.trig"
RS = "https://w3id.org/rsk/onto#"
TYPES = f"SELECT DISTINCT ?t WHERE {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }} ORDER BY ?t"
runner = CliRunner()


def rsk(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_sparql_table_and_window():
    r = rsk("sparql", DEMO, TYPES, "--at", "6")
    assert r.exit_code == 0, r.output
    assert "rs:Moving" in r.output and "rs:Pouring" in r.output and "(2 rows)" in r.output


@pytest.mark.parametrize("fmt,check", [
    ("json", lambda out: json.loads(out)["head"]["vars"] == ["t"]),
    ("csv", lambda out: out.splitlines()[0] == "t" and RS + "Moving" in out),
    ("tsv", lambda out: out.splitlines()[0] == "?t" and f"<{RS}Moving>" in out),
])
def test_sparql_formats(fmt, check):
    r = rsk("sparql", DEMO, TYPES, "--between", "4", "5", "--emit", fmt)
    assert r.exit_code == 0 and check(r.output), r.output


def test_sparql_from_file(tmp_path):
    q = tmp_path / "q.rq"
    q.write_text(TYPES)
    r = rsk("sparql", DEMO, "--file", q)
    assert r.exit_code == 0 and "rs:EmptyMoving" in r.output


def test_sparql_refuses_update_and_service():
    r = rsk("sparql", DEMO, "DELETE WHERE { ?s ?p ?o }")
    assert r.exit_code == 2 and "--allow-update" in r.output
    r = rsk("sparql", DEMO, "SELECT * WHERE { SERVICE <http://x.org/sparql> { ?s ?p ?o } }")
    assert r.exit_code == 2 and "--allow-service" in r.output


def test_sparql_update_on_store_dir(tmp_path):
    store = tmp_path / "store"
    assert rsk("merge", DEMO, "-o", store).exit_code == 0
    r = rsk("sparql", store, "DELETE WHERE { GRAPH ?g { ?e a <https://w3id.org/rsk/onto#NoAction> } }", "--allow-update")
    assert r.exit_code == 0, r.output
    r = rsk("sparql", store, TYPES)
    assert "NoAction" not in r.output and "Pouring" in r.output


def test_sparql_errors():
    r = rsk("sparql", DEMO, "SELECT ?x WHERE {\n ?x ?y }")
    assert r.exit_code == 2 and "rsk: error: query:2:" in r.output
    r = rsk("sparql", DEMO, "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l }", "--timeout", "0.2")
    assert r.exit_code == 2 and "past --timeout 0.2 s" in r.output
    r = rsk("sparql", "nope.trig", TYPES)
    assert r.exit_code == 3 and "no such file" in r.output
    r = rsk("sparql", DEMO)
    assert r.exit_code == 2 and "--file" in r.output


def test_sparql_bad_turtle(tmp_path):
    bad = tmp_path / "bad.ttl"
    bad.write_text("<urn:a> <urn:b> <urn:c> .\n<urn:a> <urn:b> .\n")
    r = rsk("sparql", bad, "ASK { ?s ?p ?o }")
    assert r.exit_code == 3 and "bad.ttl:2" in r.output


def test_merge_and_info(tmp_path):
    out = tmp_path / "both.trig"
    r = rsk("merge", DEMO, HUMAN, "-o", out)
    assert r.exit_code == 0, r.output
    r = rsk("info", out, "--emit", "json")
    info = json.loads(r.output)
    assert len(info["runs"]) == 2 and info["clips"] == 57 + 20
    assert {run["run"] for run in info["runs"]} == {"urn:rsk:run:demo-wam/run", "urn:rsk:run:demo-human/run"}
    r = rsk("info", out)
    assert r.exit_code == 0 and "clips       77" in r.output


def test_merge_into_flat_turtle_keeps_time(tmp_path):
    out = tmp_path / "flat.ttl"
    assert rsk("merge", DEMO, "-o", out).exit_code == 0
    r = rsk("sparql", out, f"SELECT ?t WHERE {{ ?e <{RS}observedIn> ?g ; a ?t }}", "--at", "0.2")
    assert r.exit_code == 0 and "rs:EmptyMoving" in r.output


def test_merge_refuses_out_as_source():
    r = rsk("merge", DEMO, "-o", DEMO)
    assert r.exit_code == 2


def test_info_not_a_store(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_text("")
    r = rsk("info", tmp_path / "d")
    assert r.exit_code == 3 and "not an rsk/Oxigraph store" in r.output


def test_info_loads_and_reports_a_killed_writers_clip_log(tmp_path):
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    from rsk.kb.graph.cliplog import END_MARK, LOG_PREFIX, LOG_SUFFIX
    from rsk.kb.graph.store import open_store

    bodies = []
    src = open_store(tmp_path / "src", durability="transaction")
    real = src.append_clip
    src.append_clip = lambda body, span: (bodies.append(body), real(body, span))
    dg = DynamicGraph(src, base="urn:rsk:run:killed/")
    for k in range(3):
        dg.add_clip("wam grasp glass_cup", 15 * k, 15 * k + 29, 30.0)
    open_store(tmp_path / "store").close()
    (tmp_path / "store" / f"{LOG_PREFIX}00000000{LOG_SUFFIX}").write_bytes(
        b"".join(b.encode() + END_MARK for b in bodies) + b"<urn:torn")
    r = runner.invoke(app, ["info", str(tmp_path / "store"), "--emit", "json"])
    assert r.exit_code == 0, r.output
    assert "loaded 3 clip(s) an interrupted writer left in its clip log" in r.stderr
    assert json.loads(r.stdout)["clips"] == 3
    r = runner.invoke(app, ["info", str(tmp_path / "store")])  # recovered once: no note again
    assert r.exit_code == 0 and "clip log" not in r.stderr
