"""`rsk episodes` and `rsk ask` through the CLI: formats, exit codes, messages."""
from __future__ import annotations

import json

import pyoxigraph as ox
from typer.testing import CliRunner

from rsk.cli.main import app

from tests.conftest import ROOT

DEMO = str(ROOT / "examples" / "demo_graph.trig")
runner = CliRunner()


def test_episodes_text_json_and_rdf(tmp_path):
    r = runner.invoke(app, ["episodes", DEMO])
    assert r.exit_code == 0 and "pouring task: wam pours cold_milk from milk_can into glass_cup" in r.output
    r = runner.invoke(app, ["episodes", DEMO, "--emit", "json"])
    data = json.loads(r.output)["episodes"][0]
    assert data["tasks"][0]["type"].endswith("#PouringTask") and data["steps"][0]["clips"]
    out = tmp_path / "ep.trig"
    r = runner.invoke(app, ["episodes", DEMO, "--emit", "trig", "-o", str(out)])
    assert r.exit_code == 0
    store = ox.Store()
    store.load(path=str(out), format=ox.RdfFormat.TRIG)
    assert store.query("ASK { ?s a <https://w3id.org/rsk/onto#Step> . ?c a <https://w3id.org/rsk/onto#Clip> }")
    r = runner.invoke(app, ["validate", str(out), "--layer", "steps"])
    assert r.exit_code == 0, r.output


def test_episodes_write_refuses_a_file():
    r = runner.invoke(app, ["episodes", DEMO, "--write"])
    assert r.exit_code == 2 and "rsk: error:" in r.output and "never rewritten" in r.output


def test_episodes_write_into_a_store(tmp_path):
    store = tmp_path / "store"
    assert runner.invoke(app, ["merge", DEMO, "-o", str(store)]).exit_code == 0
    assert runner.invoke(app, ["episodes", str(store), "--write"]).exit_code == 0
    r = runner.invoke(app, ["ask", str(store), "what did the wam pour into the glass_cup?", "--emit", "csv"])
    assert r.exit_code == 0 and r.output.splitlines()[1].startswith("cold_milk,")


def test_ask_formats_sparql_and_errors():
    r = runner.invoke(app, ["ask", DEMO, "when did the wam grasp the milk can?", "--show-sparql", "--emit", "json"])
    assert r.exit_code == 0 and "SELECT" in r.output and "\"rows\"" in r.output
    r = runner.invoke(app, ["ask", DEMO, "when did the wam grasp the glas cup?"])
    assert r.exit_code == 2 and "did you mean glass_cup" in r.output
    r = runner.invoke(app, ["ask", DEMO, "how many times did the human grasp?"])
    assert r.exit_code == 1 and "0 times" in r.output
