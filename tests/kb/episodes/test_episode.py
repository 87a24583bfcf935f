"""Steps and tasks written beside the clips, and SHACL on either layer (the crafted graph of issue 19)."""
from __future__ import annotations

import pyoxigraph as ox

from rsk.kb.episodes.episode import build_episodes, layer, with_episodes, write_episodes
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.rules.shacl import validate

RS = "https://w3id.org/rsk/onto#"

# Ground truth: a pour of cold water, then a true violation held for four clips (burning-hot water
# poured into a paper cup). What the model said adds two flickers that break temporal rules.
TRUTH = [
    ("human empty_move", 3), ("human grasp glass_cup", 3), ("human hold glass_cup with cold_water", 5),
    ("human pour cold_water from glass_cup to centric_bowl", 5), ("human move glass_cup", 3),
    ("human release glass_cup", 3), ("human empty_move", 3), ("human grasp glass_water_kettle", 3),
    ("human hold glass_water_kettle with burning_hot_water", 3),
    ("human pour burning_hot_water from glass_water_kettle to paper_cup", 4),
    ("human release glass_water_kettle", 3),
]
FLICKER = {10: "human release glass_cup",  # ending the hold: the pour then comes after a release
           1: "human pour cold_water from glass_cup to centric_bowl"}  # before any grasp


def run(flicker: bool) -> DynamicGraph:
    dg = DynamicGraph(None, base="urn:rsk:run:crafted/", fps=30.0)
    k = 0
    for text, n in TRUTH:
        for _ in range(n):
            said = FLICKER.get(k, text) if flicker else text
            conf = 0.55 if said != text else 0.95
            dg.add_clip(said, 15 * k, 15 * k + 29, 30.0, confidence=conf, token_probs=[conf] * len(said.split()))
            k += 1
    return dg


def violations(store) -> set[tuple]:
    return {(r.rule, r.entities) for r in validate(store).results if r.severity == "Violation"}


def test_shacl_on_steps_reports_fewer_violations_and_keeps_the_true_ones():
    said = run(flicker=True)
    episodes = build_episodes(said.store)
    write_episodes(said.store, episodes)
    on_clips = [r for r in validate(layer(said.store, "clips")).results if r.severity == "Violation"]
    on_steps = [r for r in validate(layer(said.store, "steps")).results if r.severity == "Violation"]
    assert len(on_steps) < len(on_clips)
    truth = violations(run(flicker=False).store)
    assert ("PourTemperatureShape", ("human", "burning_hot_water", "paper_cup")) in truth
    clips_found = {(r.rule, r.entities) for r in on_clips}
    steps_found = {(r.rule, r.entities) for r in on_steps}
    removed = clips_found - steps_found
    assert {"PourSourceGraspedShape", "PourSourceNotReleasedShape"} <= {rule for rule, _ in removed}
    assert not removed & truth  # nothing true was smoothed away
    assert truth <= steps_found


def test_steps_have_time_provenance_and_tasks():
    said = run(flicker=True)
    result = with_episodes(said.store)
    ep = result.episodes[0]
    assert [t.type.iri.rsplit("#", 1)[-1] for t in ep.tasks] == ["PouringTask", "PouringTask"]
    assert (ep.tasks[0].source, ep.tasks[0].destination, ep.tasks[0].patient) == ("glass_cup", "centric_bowl", "cold_water")
    store = result.store
    rows = store.query(f"""SELECT ?clip WHERE {{ ?s <{RS}stepIndex> 2 ; <http://www.w3.org/ns/prov#wasDerivedFrom> ?clip }}""").rows
    assert len(rows) == ep.steps[2].clips
    ask = store.query(f"""ASK {{ ?s a <{RS}Step> ; <http://www.w3.org/2006/time#hasBeginning>/<http://www.w3.org/2006/time#inTimePosition>/<http://www.w3.org/2006/time#numericPosition> ?t .
      GRAPH ?s {{ ?e <{RS}inStep> ?s ; <{RS}directlyFollowedBy> ?n }} ?c <{RS}expectedNext>/<{RS}confidence> ?p . ?c a <{RS}Clip> }}""")
    assert bool(ask)
    # the raw clips are all still there
    assert len(store.query(f"SELECT ?c WHERE {{ ?c a <{RS}Clip> }}").rows) == sum(n for _, n in TRUTH)
    assert isinstance(layer(store, "steps"), ox.Store)
