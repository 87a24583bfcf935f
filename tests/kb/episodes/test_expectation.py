"""What comes next while captioning: the recorder's Expectations consumer, in the graph and in the JSON lines."""
from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from rdflib import Dataset, Namespace, URIRef

from rsk.clip import ClipObservation
from rsk.kb.episodes.episode import with_episodes
from rsk.kb.episodes.grammar import TaskGrammar
from rsk.kb.graph.recorder import record_run

from ..graph.test_recorder import Clips

RS = Namespace("https://w3id.org/rsk/onto#")
B = "urn:rsk:run:expect/"
SAID = (["human empty_move"] * 3 + ["human grasp glass_cup"] * 3 + ["human hold glass_cup with cold_water"] * 2
        + ["human pour cold_water from glass_cup to centric_bowl"] * 4 + ["human release glass_cup"] * 2)


def clips(reaching: tuple = ()) -> Clips:
    """The clips of SAID; with `reaching`, the reach's clips carry it as their anticipation."""
    out = []
    for k, text in enumerate(SAID):
        words = tuple(text.split())
        out.append(ClipObservation(index=k, start_frame=15 * k, end_frame=15 * k + 29, start=k / 2, end=k / 2 + 29 / 30,
                                   fps=30.0, tokens=words, probs=(0.92,) * len(words),
                                   anticipation=reaching if "empty_move" in words else ()))
    return Clips(out)


# what the captioner says the reaching hand is about to take or point at (rsk.captioner.pipeline.ANTICIPATED);
# `with` is no object: that entry is dropped
REACHING = (("grasp", "glass_cup", 0.6), ("point", "with", 0.9))


def test_the_reach_names_the_object_the_captioner_anticipates():
    """While the hand reaches, no clip has named what it will take; the captioner's own decoder, asked what
    follows `human grasp`, has. The expected grasp names it, at the joint probability of the grasp and
    that object; where the anticipation is no object, or the clip has none, the object stays unknown."""
    plain, seen = io.StringIO(), io.StringIO()
    record_run(clips(), emit="jsonl", sink=plain, base=B, expect=True)
    record_run(clips(REACHING), emit="jsonl", sink=seen, base=B, expect=True)
    before = [json.loads(line) for line in plain.getvalue().splitlines()]
    after = [json.loads(line) for line in seen.getvalue().splitlines()]
    assert after[1]["anticipation"] == [{"action": "grasp", "word": "glass_cup", "probability": 0.6},
                                        {"action": "point", "word": "with", "probability": 0.9}]
    assert before[1]["anticipation"] == [] and after[4]["anticipation"] == []
    for k in range(3):  # the reach
        assert (before[k]["expected_next"]["action"], before[k]["expected_next"]["object"]) == ("grasp", None)
        assert (after[k]["expected_next"]["action"], after[k]["expected_next"]["object"]) == ("grasp", "glass_cup")
        assert after[k]["expected_next"]["sentence"] == "human grasp glass_cup"
        ratio = after[k]["expected_next"]["probability"] / before[k]["expected_next"]["probability"]
        assert abs(ratio - 0.6) < 2e-3, ratio  # P(grasp) x P(glass_cup | grasp)
    assert [a["expected_next"] for a in after[3:]] == [b["expected_next"] for b in before[3:]]


def test_each_clip_says_what_comes_next_in_its_json_line():
    sink = io.StringIO()
    run = record_run(clips(), emit="jsonl", sink=sink, base=B, expect=True)
    lines = [json.loads(line) for line in sink.getvalue().splitlines()]
    assert run.clips == len(lines) == len(SAID)
    expected = [line["expected_next"] for line in lines]
    assert all(e is not None and 0 < e["probability"] <= 1 for e in expected)
    # reaching: a grasp comes next (of what, no clip has said yet); grasping: a hold of the cup; pouring: a move
    assert (expected[1]["action"], expected[1]["object"]) == ("grasp", None)
    assert (expected[4]["agent"], expected[4]["action"], expected[4]["object"]) == ("human", "hold", "glass_cup")
    assert (expected[10]["action"], expected[10]["object"]) == ("move", "glass_cup")
    assert set(expected[4]) == {"sentence", "agent", "action", "object", "substance", "destination", "probability"}


@pytest.mark.parametrize("reaching", [(), REACHING], ids=["said", "anticipated"])
def test_the_graph_holds_each_clips_expectation_as_rsk_episodes_derives_it(tmp_path: Path, reaching):
    out = tmp_path / "run.trig"
    record_run(clips(reaching), out=out, base=B, expect=True)
    ds = Dataset()
    ds.parse(out, format="trig")
    clip = URIRef(f"{B}clip/4")
    node = ds.value(clip, RS.expectedNext)
    assert node == URIRef(f"{B}clip/4/next")
    assert ds.value(node, RS.expectedAction) == RS.Holding
    assert ds.value(node, RS.expectedObject) == URIRef(f"{B}entity/glass_cup")
    assert 0 < ds.value(node, RS.confidence).toPython() <= 1
    def said(n):
        obj = ds.value(n, RS.expectedObject)
        return str(ds.value(n, RS.expectedAction)), str(obj) if obj else None, ds.value(n, RS.confidence).toPython()

    written = {str(s): said(o) for s, o in ds.subject_objects(RS.expectedNext)}
    assert len(written) == len(SAID)
    # `rsk episodes` recomputes every clip's expectation from the clips up to it: the same as while captioning
    grammar = TaskGrammar.load()
    derived = with_episodes(out).episodes[0]
    again = {o.ref: (grammar.classes[e.key.action], f"{B}entity/{e.key.obj}" if e.key.obj else None, e.probability)
             for o, e in zip(derived.observations, derived.clip_expected)}
    assert written == again
    if reaching:  # the anticipation is in the graph (rs:anticipation), so the derived reach names the cup too
        assert json.loads(str(ds.value(URIRef(f"{B}clip/0"), RS.anticipation))) == [list(r) for r in REACHING]
        assert written[f"{B}clip/0"][1] == f"{B}entity/glass_cup"


def test_no_expect_writes_none():
    sink = io.StringIO()
    record_run(clips(), emit="jsonl", sink=sink, base=B, expect=False)
    assert all(json.loads(line)["expected_next"] is None for line in sink.getvalue().splitlines())
    trig = io.StringIO()
    record_run(clips(), emit="trig", sink=trig, base=B, expect=False)
    assert "expectedNext" not in trig.getvalue()


@pytest.mark.parametrize("junk", ['"not json"', '"{\\"grasp\\": 1}"', '"[[\\"grasp\\", \\"glass_cup\\", \\"NaN\\"]]"',
                                  '"[[\\"grasp\\", \\"glass_cup\\", 7]]"', '"[[\\"grasp\\", \\"with\\", 0.5]]"',
                                  '"' + "[" * 5000 + '"', '"[[\\"grasp\\"]]"', "42"])
def test_an_anticipation_that_is_not_one_is_left_out(tmp_path: Path, junk):
    """A saved graph from elsewhere may hold anything in rs:anticipation: what is not [action, word,
    probability] naming an object is ignored, and the reach's grasp stays of an unknown object."""
    out = tmp_path / "run.trig"
    record_run(clips(), out=out, base=B, expect=False)
    text = out.read_text()
    out.write_text(text + f"\n<{B}clip/1> <{RS}anticipation> {junk} .\n")
    episode = with_episodes(out).episodes[0]
    assert episode.observations[1].anticipation == {}
    assert episode.clip_expected[1].key.action == "grasp" and episode.clip_expected[1].key.obj is None
