"""The step table (the fast path of `ask`) answers every question form with the rows the SPARQL gives."""
from __future__ import annotations

import pytest

from rsk.kb.episodes.episode import with_episodes
from rsk.kb.episodes.question import INDEX_CACHE, ask, question_index

from tests.conftest import ROOT

PAST = {"grasp": "grasped", "hold": "held", "move": "moved", "pour": "poured", "release": "released",
        "point": "pointed at"}
IN_HAND = ("grasp", "hold", "move", "pour", "release")


def questions(episodes) -> list[str]:
    """Questions of every form about every step of the episodes (as benchmarks/bench_ask.py generates them)."""
    out = ["what happens next?"]
    for ep in episodes:
        steps = ep.steps
        for s in steps:
            k = s.key
            if not (k.agent and k.action in (*IN_HAND, "point") and k.obj):
                continue
            what = k.substance if k.action == "pour" else k.obj
            verb = k.action if k.action != "point" else "point at"
            out += [f"who {PAST[k.action]} the {k.obj}?", f"what did the {k.agent} {verb}?",
                    f"when did the {k.agent} {verb} the {what}?", f"how long did the {k.agent} {verb} the {what}?",
                    f"how many times did the {k.agent} {verb} the {what}?",
                    f"what happened after the {k.agent} {PAST[k.action]} the {what}?",
                    f"what happened before the {k.agent} {PAST[k.action]} the {what}?",
                    f"what happened after the {k.agent} {PAST[k.action]}?",
                    f"what was the {k.agent} holding at {round((s.start + s.end) / 2, 2)} s?",
                    f"what was the {k.agent} holding at {round(s.start, 2)} s?",
                    f"what is in the {k.obj} now?", f"what is in the {k.obj} at {round(s.end, 2)} s?",
                    f"what will the {k.agent} do next?"]
            if k.action == "pour" and k.destination:
                out += [f"what did the {k.agent} pour into the {k.destination}?",
                        f"what did the {k.agent} pour from the {k.obj}?",
                        f"which container did the {k.agent} pour {k.substance} from?",
                        f"which container did the {k.agent} pour {k.substance} into?",
                        f"what is in the {k.destination} now?"]
    out += ["who grasped the container?", "what did the human grasp?", "how many times did the human grasp?"]
    return list(dict.fromkeys(out))


def same_answers(store, qs: list[str]) -> dict[str, int]:
    """Ask each question both ways; the rows must be equal (values, intervals, steps, clips, order)."""
    forms: dict[str, int] = {}
    for q in qs:
        reference = ask(store, q, fast=False)
        fast = ask(store, q, fast=True)
        assert fast.rows == reference.rows, q
        assert fast.summary == reference.summary, q
        assert fast.path == ("sparql" if reference.question.form == "next" else "index"), q
        forms[fast.question.form] = forms.get(fast.question.form, 0) + bool(fast.rows)
    return forms


@pytest.fixture(scope="module")
def demo():
    return with_episodes(ROOT / "examples" / "demo_graph.trig", causal=False)


def test_every_form_on_the_demo_run(demo):
    forms = same_answers(demo.store, questions(demo.episodes))
    every = {"who", "what", "from", "into", "when", "how long", "how many", "holding at", "after", "before",
             "contents", "next"}
    assert every <= set(forms) and all(forms[f] for f in every), forms  # each form has questions that answer


SCRIPT = (["{a} empty_move"] * 3 + ["{a} grasp glass_cup"] * 3 + ["{a} hold glass_cup with cold_water"] * 2
          + ["{a} move glass_cup with cold_water"] * 2 + ["{a} pour cold_water from glass_cup to centric_bowl"] * 4
          + ["{a} move glass_cup"] * 2 + ["{a} release glass_cup"] * 2 + ["{a} empty_move"] * 2
          + ["{a} grasp plastic_bottle"] * 2 + ["{a} pour beverage from plastic_bottle to centric_bowl"] * 3
          + ["{a} release plastic_bottle"] * 2 + ["{a} empty_move"] * 2)


def write_runs(path, runs: dict[str, str], repeats: int = 2, offset: int = 0):
    """Runs of SCRIPT (agent per run) into a store folder, each `repeats` times, on the same clock."""
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    for name, agent in runs.items():
        with DynamicGraph(path, base=f"urn:rsk:run:{name}/") as dg:
            k = offset
            for _ in range(repeats):
                for caption in SCRIPT:
                    dg.add_clip(caption.format(a=agent), 15 * k, 15 * k + 29, 30.0, confidence=0.9)
                    k += 1


def test_two_runs_in_a_store_folder_and_a_stale_index_is_rebuilt(tmp_path):
    from rsk.kb.graph.store import open_store

    path = tmp_path / "store"
    write_runs(path, {"a": "human", "b": "wam"})  # two runs on one clock: steps that start together
    run = with_episodes(path, write=True, causal=False)
    episodes = run.episodes
    run.store.close()
    qs = questions(episodes)
    reader = open_store(path, read_only=True)
    try:
        assert ask(reader, "what did the human pour into the centric_bowl?").path == "index"  # a folder: the table
        assert (path / INDEX_CACHE).exists()
        forms = same_answers(reader, qs)
        assert forms["contents"] and forms["after"] and forms["before"] and forms["holding at"]
        before = ask(reader, "how many times did the human grasp the glass_cup?")
        assert before.summary == "2 times"
    finally:
        reader.close()
    import json

    from rsk.kb.episodes.question import StepIndex
    from rsk.kb.graph.timeindex import store_stamp

    # the next reader loads the kept table; its role index (for the SPARQL path) comes from the shapes
    second = open_store(path, read_only=True)
    try:
        loaded, built = question_index(second), StepIndex.from_store(second)
        assert loaded.table.role_rows is None and sorted(loaded.spans) == sorted(built.spans)
        assert sorted(loaded.roles.roles) == sorted(built.roles.roles) and loaded.roles.classes == built.roles.classes
        assert sorted(loaded.roles.types) == sorted(built.roles.types) and loaded.last == built.last
        assert same_answers(second, qs[:40])
    finally:
        second.close()
    # a file of the first version (no step table) under the right stamp is not used either

    kept = json.loads((path / INDEX_CACHE).read_text())
    assert StepIndex.load(path / INDEX_CACHE, store_stamp(path)).table is not None
    old = {k: v for k, v in kept.items() if k not in ("version", "table")}
    (path / INDEX_CACHE).write_text(json.dumps(old))
    assert StepIndex.load(path / INDEX_CACHE, store_stamp(path)) is None
    # the store changes: two more rounds of the human's run; the kept index no longer fits the store's files
    write_runs(path, {"a": "human"}, repeats=2, offset=len(SCRIPT) * 2)
    run = with_episodes(path, write=True, causal=False)
    run.store.close()
    again = open_store(path, read_only=True)
    try:
        after = ask(again, "how many times did the human grasp the glass_cup?")
        assert after.path == "index" and after.summary == "4 times"
        assert after.rows == ask(again, "how many times did the human grasp the glass_cup?", fast=False).rows
    finally:
        again.close()


def test_a_write_through_the_store_object_rebuilds_its_index(demo):
    from rsk.kb.graph.store import open_store

    store = open_store(None)
    store.load(demo.store.dump(), "nquads")
    q = "what did the wam grasp?"
    assert ask(store, q, fast=True).values == ["milk_can", "plastic_bottle"]
    step = ask(store, q, fast=True).rows[0][3]
    store.update(f"DELETE WHERE {{ GRAPH <{step}> {{ ?s ?p ?o }} }}")  # the grasp of the milk can is gone
    assert ask(store, q, fast=True).values == ["plastic_bottle"] == ask(store, q, fast=False).values


def test_a_step_graph_naming_its_own_step_is_a_shape_of_its_own(demo):
    from rsk.kb.graph.store import open_store

    store = open_store(None)
    store.load(demo.store.dump(), "nquads")
    q = "what did the wam grasp?"
    step = ask(store, q, fast=True).rows[0][3]
    store.update(f"PREFIX rs: <https://w3id.org/rsk/onto#> INSERT DATA {{ GRAPH <{step}> {{ "
                 f"<{step}/event> rs:hasPatient <{step}> . <{step}> a rs:Container }} }}")
    fast = ask(store, q, fast=True)
    assert fast.rows == ask(store, q, fast=False).rows and step.rsplit("/", 1)[1] in fast.values
    table = question_index(store).table
    assert len(table.members[table.shape_of[table.id_of[step]]]) == 1


def test_steps_not_as_rsk_writes_them_keep_the_sparql_path(demo):
    from rsk.kb.graph.store import open_store

    store = open_store(None)
    store.load(demo.store.dump(), "nquads")
    store.update("PREFIX rs: <https://w3id.org/rsk/onto#> "
                 "INSERT DATA { GRAPH <urn:x:g> { <urn:x:e> rs:inStep <urn:x:g> } }")
    assert question_index(store).table is None
    answer = ask(store, "what did the wam grasp?", fast=True)
    assert answer.path == "sparql" and answer.values == ["milk_can", "plastic_bottle"]
