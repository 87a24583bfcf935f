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


def test_episodes_and_caption_take_the_workcell(tmp_path):
    """`rsk episodes --agents human,wam` on a saved run where a human points and withdraws: the last step's
    expected next is the WAM's reach (a human beside a robot hands over), where without it the human grasps
    what it pointed at; `rsk caption --agents` with a word that names no manipulator is refused (exit 2)."""
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    dg = DynamicGraph(None, base="urn:rsk:run:cell/", fps=30.0)
    k = 0
    for text in ("human empty_move",) * 3 + ("human point glass_cup",) * 3 + ("human empty_move",) * 3:
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0, confidence=0.95, token_probs=[0.95] * len(text.split()))
        k += 1
    saved = tmp_path / "run.nq"
    saved.write_bytes(dg.store.dump())

    def last_expected(*extra):
        r = runner.invoke(app, ["episodes", str(saved), "--emit", "json", *extra])
        assert r.exit_code == 0, r.output
        step = json.loads(r.output)["episodes"][0]["steps"][-1]
        return step["action"], step["expected_next"]

    assert last_expected()[1]["agent"] == "human" and last_expected()[1]["action"] == "grasp"
    action, nxt = last_expected("--agents", "human,wam")
    assert action == "empty_move" and (nxt["agent"], nxt["action"]) == ("wam", "empty_move")
    r = runner.invoke(app, ["episodes", str(saved), "--agents", "human,cup"])
    assert r.exit_code == 2 and r.output.count("rsk: error:") == 1 and "'cup' is not an agent word" in r.output
    r = runner.invoke(app, ["caption", str(ROOT / "examples" / "pour.mp4"), "--agents", "robbot", "-o",
                            str(tmp_path / "x.ttl")])
    assert r.exit_code == 2 and "'robbot' is not an agent word" in r.output and not (tmp_path / "x.ttl").exists()
    for cell, said in ((None, "human grasp glass_cup"), ("human,wam", "wam empty_move")):
        r = runner.invoke(app, ["ask", str(saved), "what happens next?", "--emit", "csv",
                                *(["--agents", cell] if cell else [])])
        assert r.exit_code == 0 and r.output.splitlines()[1].startswith(said + ","), r.output
    store = tmp_path / "store"
    assert runner.invoke(app, ["merge", str(saved), "-o", str(store)]).exit_code == 0
    assert runner.invoke(app, ["episodes", str(store), "--write"]).exit_code == 0
    r = runner.invoke(app, ["ask", str(store), "what happens next?", "--agents", "human,wam"])
    assert r.exit_code == 0 and "holds its steps already" in r.output
    # while captioning: beside a WAM, the human's first reach is expected to end in a pointing
    expected = {}
    for cell in (None, "human,wam"):
        out = tmp_path / f"pour-{cell}.jsonl"
        r = runner.invoke(app, ["caption", str(ROOT / "examples" / "pour.mp4"), "--emit", "jsonl", "-o", str(out),
                                "--no-progress", *(["--agents", cell] if cell else [])])
        assert r.exit_code == 0, r.output
        expected[cell] = [(json.loads(line)["expected_next"] or {}).get("action")
                          for line in out.read_text().splitlines()]
    assert expected[None][1] == "grasp" and expected["human,wam"][1] == "point"
    assert expected[None][2:] == expected["human,wam"][2:]


def test_a_transition_table_learned_from_your_own_labels(tmp_path):
    """tools/learn_transitions.py on a labels file of pick-and-place runs (grasp, move, release: no pour,
    no hold) writes a table; `rsk episodes --transitions` and `rsk ask --transitions` then expect what those
    runs did, where the bundled table (the synthetic script) expects a hold after the grasp and a pour after
    the move. A table that is not one is refused in one line, before the source is read."""
    import subprocess
    import sys

    from rsk.kb.graph.dynamic_graph import DynamicGraph

    (tmp_path / "clips").mkdir()
    lines = []
    for i in range(3):
        (tmp_path / "clips" / f"run{i}.mp4").write_bytes(b"not read here")
        lines.append(json.dumps({"clip": f"clips/run{i}.mp4", "segments": [
            {"from_s": 0.0, "to_s": 1.5, "command": "ur_arm empty_move"},
            {"from_s": 1.5, "to_s": 3.0, "command": "ur_arm grasp centric_mug"},
            {"from_s": 3.0, "to_s": 5.0 + i, "command": "ur_arm move centric_mug"},
            {"from_s": 5.0 + i, "to_s": 6.0 + i, "command": "ur_arm release centric_mug"},
            {"from_s": 6.0 + i, "to_s": 8.0 + i, "command": "ur_arm empty_move"}]}))
    labels = tmp_path / "pick_and_place_labels.jsonl"
    labels.write_text("\n".join(lines) + "\n")
    table = tmp_path / "pick-and-place.json"
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "learn_transitions.py"), str(labels), "-o", str(table)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    learned = json.loads(table.read_text())
    assert learned["counts"]["Grasping"] == {"ObjectMoving": 3} and learned["counts"]["ObjectMoving"] == {"Releasing": 3}
    assert "hand labels of 3 runs" in learned["source"]
    # examples/pick_and_place.json, which docs/episodes.md runs `rsk episodes` and `rsk caption` with, is this table
    assert learned == json.loads((ROOT / "examples" / "pick_and_place.json").read_text())

    dg = DynamicGraph(None, base="urn:rsk:run:place/", fps=30.0)
    for k, text in enumerate(("robot empty_move",) * 3 + ("robot grasp centric_mug",) * 3 + ("robot move centric_mug",) * 4):
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0, confidence=0.95, token_probs=[0.95] * len(text.split()))
    saved = tmp_path / "run.nq"
    saved.write_bytes(dg.store.dump())

    def expected(*extra):
        r = runner.invoke(app, ["episodes", str(saved), "--emit", "json", *extra])
        assert r.exit_code == 0, r.output
        return [(s["action"], (s["expected_next"] or {}).get("action")) for s in json.loads(r.output)["episodes"][0]["steps"]]

    assert expected() == [("empty_move", "grasp"), ("grasp", "hold"), ("move", "pour")]
    assert expected("--transitions", str(table)) == [("empty_move", "grasp"), ("grasp", "move"), ("move", "release")]
    r = runner.invoke(app, ["ask", str(saved), "what happens next?", "--emit", "csv", "--transitions", str(table)])
    assert r.exit_code == 0 and r.output.splitlines()[1].startswith("robot release centric_mug,"), r.output

    # while captioning: the expected next step (and perception's action filter) follow the table too
    said = {}
    for extra in ((), ("--transitions", str(table))):
        out = tmp_path / f"pour{len(extra)}.jsonl"
        r = runner.invoke(app, ["caption", str(ROOT / "examples" / "pour.mp4"), "--emit", "jsonl", "-o", str(out),
                                "--no-progress", *extra])
        assert r.exit_code == 0, r.output
        said[bool(extra)] = [(json.loads(line)["caption"].split()[1], (json.loads(line)["expected_next"] or {}).get("action"))
                             for line in out.read_text().splitlines()]
    assert [c for c, _ in said[False]] == [c for c, _ in said[True]]  # the model's words: the same
    grasp = [i for i, (c, _) in enumerate(said[False]) if c == "grasp"]
    assert grasp and {said[False][i][1] for i in grasp} == {"hold"} and {said[True][i][1] for i in grasp} == {"move"}
    bad = tmp_path / "bad.json"
    for text, message in (("{not json", "not JSON"), ('{"counts": {}}', "whose \"counts\" maps each phase"),
                          ('{"counts": {"Grasping": {"Moving": 1}}}', "'Moving', which is no action class"),
                          ('{"counts": {"Grasping": {"ObjectMoving": -1}}}', "counts of at least 0")):
        bad.write_text(text)
        r = runner.invoke(app, ["episodes", str(tmp_path / "no-such-source.trig"), "--transitions", str(bad)])
        assert r.exit_code == 3 and r.output.count("\n") == 1 and message in r.output, (text, r.output)
    r = runner.invoke(app, ["episodes", str(saved), "--transitions", str(tmp_path / "missing.json")])
    assert r.exit_code == 3 and "no such transition table" in r.output
    out = tmp_path / "never.ttl"
    r = runner.invoke(app, ["caption", str(ROOT / "examples" / "pour.mp4"), "-o", str(out), "--transitions", str(bad)])
    assert r.exit_code == 3 and "counts of at least 0" in r.output and not out.exists()
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "learn_transitions.py"), str(tmp_path / "none.jsonl")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 3 and "no such dataset folder or labels file" in r.stderr
