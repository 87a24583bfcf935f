"""rsk.kb.graph.state: the start state written into every clip, derived on load, per run, in clip
order whatever order the clips arrive in, and replayed when a run is resumed."""
from __future__ import annotations

import random

import pyoxigraph as ox
from rdflib import Dataset

from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.state import ClipEvent, RunState
from rsk.kb.ontology.terms import RS
from rsk.kb.rules.shacl import add_state, prepare, validate

from ..rules._shacl_graphs import clip, trig

WAM, CUP, BOTTLE = "urn:rsk:run:t/entity/wam", "urn:rsk:run:t/entity/glass_cup", "urn:rsk:run:t/entity/bottle"
CAPTIONS = ["wam grasp glass_cup", "wam hold glass_cup", "wam pour cold_water from glass_cup to centric_bowl",
            "wam release glass_cup", "none", "wam pour cold_water from glass_cup to centric_bowl",
            "human grasp plastic_bottle", "human grasp paper_cup", "human grasp glass_cup"]


def event(action, agent=WAM, patient=CUP) -> ClipEvent:
    return ClipEvent.of([RS[action]], [(RS.hasAgent, agent), (RS.hasPatient, patient)])


def test_grips_record_last_grasp_hold_release_and_what_is_held():
    state = RunState()
    assert state.grips(event("Grasping")) == []  # nothing happened before clip 0
    state.advance(0, event("Grasping"))
    state.advance(1, event("Holding"))
    [grip] = state.grips(event("Pouring", patient="urn:x:water"))  # what the wam holds
    assert (grip.agent, grip.thing, grip.last, grip.held) == (WAM, CUP, {"grasp": 0, "hold": 1}, True)
    state.advance(2, event("Releasing"))
    assert state.grips(event("Moving", patient=BOTTLE)) == []  # let go, and no history with the bottle
    [grip] = state.grips(event("Grasping"))  # its own pair is written even when not held
    assert (grip.last, grip.held) == ({"grasp": 0, "hold": 1, "release": 2}, False)


def store_of(dg: DynamicGraph) -> ox.Store:
    """A pyoxigraph copy of what a dynamic graph's store holds (through the Store protocol's dump)."""
    store = ox.Store()
    store.bulk_load(dg.store.dump(), ox.RdfFormat.N_QUADS)
    return store


def state_rows(store) -> list[tuple]:
    q = f"""SELECT ?c ?agent ?thing ?grasp ?hold ?release ?held WHERE {{
      ?c <{RS.startState}>/<{RS.grip}> ?g . ?g <{RS.gripAgent}> ?agent ; <{RS.gripObject}> ?thing .
      OPTIONAL {{ ?g <{RS.lastGraspIndex}> ?grasp }} OPTIONAL {{ ?g <{RS.lastHoldIndex}> ?hold }}
      OPTIONAL {{ ?g <{RS.lastReleaseIndex}> ?release }} OPTIONAL {{ ?g <{RS.held}> ?held }} }}"""
    return sorted(tuple(x.value if x is not None else None for x in row) for row in store.query(q))


def test_dynamic_graph_writes_the_state_validate_would_derive():
    dg = DynamicGraph(None, base="urn:rsk:run:s/")
    for k, caption in enumerate(CAPTIONS):
        dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0)
    written = state_rows(store_of(dg))
    assert ("urn:rsk:run:s/clip/8", "urn:rsk:run:s/entity/human", "urn:rsk:run:s/entity/paper_cup",
            "7", None, None, "true") in written
    # every clip carries a start state, so validate keeps it; derived afresh it is the same
    work = prepare(store_of(dg), None)
    assert add_state(work, only_missing=True) == set()
    assert add_state(work, only_missing=False) == {"urn:rsk:run:s/run"}
    assert state_rows(work) == written
    assert validate(dg.store, state="derive").results == validate(dg.store).results


def test_an_old_graph_without_state_gets_it_on_load():
    text = trig(clip(0, "grasping", "wam", "glass_cup"), clip(1, "releasing", "wam", "glass_cup"),
                clip(2, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl"))
    data = Dataset().parse(data=text, format="trig")
    assert [r.rule for r in validate(data).results] == ["PourSourceNotReleasedShape"]
    # as stored, the graph has no state, so a plain SHACL engine finds nothing over time
    assert validate(data, state="stored").results == []


def test_clips_out_of_order_give_the_same_state_and_results():
    clips = [clip(k, *args) for k, args in enumerate([
        ("grasping", "wam", "glass_cup"), ("holding", "wam", "glass_cup"), ("releasing", "wam", "glass_cup"),
        ("pouring", "wam", "cold_water", "glass_cup", "centric_bowl"), ("grasping", "human", "glass_cup"),
        ("releasing", "wam", "glass_cup"), ("releasing", "human", "glass_cup"), ("releasing", "human", "glass_cup")])]
    ordered = validate(Dataset().parse(data=trig(*clips), format="trig"))
    shuffled = clips[:]
    random.Random(3).shuffle(shuffled)
    assert shuffled != clips
    again = validate(Dataset().parse(data=trig(*shuffled), format="trig"))
    assert [r.line() for r in again.results] == [r.line() for r in ordered.results]
    assert [r.clip_index for r in ordered.results] == [3, 5]


def test_state_is_per_run_in_a_merged_store(tmp_path):
    store = ox.Store()
    for base, captions in (("urn:rsk:run:a/", ["wam grasp glass_cup", "wam hold glass_cup"]),
                           ("urn:rsk:run:b/", ["wam hold glass_cup", "wam release glass_cup"])):
        dg = DynamicGraph(None, base=base)
        for k, caption in enumerate(captions):
            dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0)
        store.bulk_load(dg.store.dump(), ox.RdfFormat.N_QUADS)
    # run b never grasped its own glass cup, whatever run a did with its own
    report = validate(store)
    assert [(r.clip, r.rule) for r in report.results] == [("urn:rsk:run:b/clip/0", "HoldAfterGraspShape"),
                                                         ("urn:rsk:run:b/clip/1", "ReleaseAfterGraspShape")]
    assert validate(store, state="derive").results == report.results


def test_a_resumed_run_goes_on_from_its_stored_state(tmp_path):
    path = tmp_path / "store"
    with DynamicGraph(path, base="urn:rsk:run:r/") as dg:
        dg.add_clip("wam grasp glass_cup", 0, 29, 30.0)
    with DynamicGraph(path, base="urn:rsk:run:r/") as dg:  # a second process, same run
        assert dg.clips_written == 1
        dg.add_clip("wam pour cold_water from glass_cup to centric_bowl", 15, 44, 30.0)
        rows = state_rows(store_of(dg))
        report = validate(dg.store, state="stored")
    assert ("urn:rsk:run:r/clip/1", "urn:rsk:run:r/entity/wam", "urn:rsk:run:r/entity/glass_cup",
            "0", None, None, "true") in rows
    assert report.results == []


def test_stored_state_is_what_plain_shacl_reads_and_derive_recomputes():
    dg = DynamicGraph(None, base="urn:rsk:run:e/")
    for k, caption in enumerate(["wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl"]):
        dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0)
    # someone edits the stored state: clip 1's grip is gone
    dg.store.update(f"DELETE WHERE {{ <urn:rsk:run:e/clip/1/state> <{RS.grip}> ?g . ?g ?p ?o }}")
    assert [r.rule for r in validate(dg.store).results] == ["PourSourceGraspedShape"]
    assert validate(dg.store, state="derive").results == []
