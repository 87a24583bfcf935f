"""Questions in controlled English compiled to SPARQL and answered over the steps."""
from __future__ import annotations

import pytest

from rsk.kb.episodes.episode import with_episodes
from rsk.kb.episodes.question import QuestionError, ask, compile_question

from tests.conftest import ROOT


@pytest.fixture(scope="module")
def store():
    return with_episodes(ROOT / "examples" / "demo_graph.trig", causal=False).store


# examples/demo_graph.trig: the WAM pours cold milk from a milk can into a glass cup, then a drink
# from a plastic bottle into a centric mug (tools/make_demo_graph.py).
@pytest.mark.parametrize("question, answer", [
    ("what did the wam pour into the glass_cup?", ["cold_milk"]),
    ("who grasped the bottle?", ["wam"]),  # a class stands for its subclasses: plastic_bottle is a bottle
    ("what did the wam grasp?", ["milk_can", "plastic_bottle"]),
    ("which container did the wam pour beverage from?", ["plastic_bottle"]),
    ("what was the wam holding at 4.5 s?", ["milk_can"]),
    ("what is in the centric_mug now?", ["beverage"]),
    ("what happened after the wam grasped the milk can?", ["wam hold milk_can with cold_milk"]),
])
def test_answers(store, question, answer):
    assert ask(store, question).values == answer


def test_counts_durations_and_intervals(store):
    a = ask(store, "how many times did the wam grasp?")
    assert a.summary == "2 times" and [r[1] < r[2] for r in a.rows] == [True, True]
    assert ask(store, "how long did the wam pour cold_milk?").summary.endswith("s in all")
    assert "clips" in ask(store, "when did the wam grasp the milk_can?").json()
    assert ask(store, "when did the wam grasp the milk_can?").csv().startswith("agent,from (s),to (s),step,clips")


def test_unknown_words_get_suggestions_and_unknown_forms_the_list():
    with pytest.raises(QuestionError, match="did you mean glass_cup"):
        compile_question("when did the wam grasp the glas cup?")
    with pytest.raises(QuestionError, match="the forms are: who <verb> <object>"):
        compile_question("why did the wam grasp the glass_cup?")


def test_time_questions_bind_the_steps_in_range(store):
    a = ask(store, "what was the wam holding at 4.5 s?")
    assert a.steps_bound and "VALUES ?step" in a.question.sparql


@pytest.mark.parametrize("question", [
    "who grasped the bottle?", "what did the wam grasp?", "when did the wam grasp the milk_can?",
    "how many times did the wam grasp?", "which container did the wam pour cold_milk from?",
    "what did the wam pour into the glass_cup?", "what happened after the wam grasped the milk can?",
    "what happened before the wam released the plastic_bottle?", "what is in the centric_mug now?",
    "what is in the glass_cup at 12 s?",
])
def test_the_role_index_binds_few_steps_and_changes_no_answer(store, question):
    from rsk.kb.episodes.question import step_index

    answer = ask(store, question)
    assert answer.steps_bound and "VALUES ?step" in answer.question.sparql
    assert len(answer.steps_bound) < len(step_index(store))
    unbound = store.query(compile_question(question).sparql).rows
    assert sorted(map(str, unbound)) == sorted(map(str, store.query(answer.question.sparql).rows))


def test_the_step_index_is_kept_beside_a_store_and_answers_the_same(tmp_path):
    from rsk.kb.episodes.question import INDEX_CACHE, StepIndex, question_index
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    from rsk.kb.graph.store import open_store
    from rsk.kb.graph.timeindex import store_stamp

    with DynamicGraph(tmp_path / "store", base="urn:rsk:run:ix/") as dg:
        for k, caption in enumerate(["human empty_move"] * 2 + ["human grasp glass_cup"] * 2
                                    + ["human pour cold_water from glass_cup to centric_bowl"] * 3
                                    + ["human release glass_cup"] * 2 + ["human empty_move"] * 2):
            dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.9)
    with_episodes(tmp_path / "store", write=True, causal=False).store.close()
    question = "which container did the human pour cold_water into?"
    store = open_store(tmp_path / "store", read_only=True)
    try:
        built = ask(store, question)
        assert built.values == ["centric_bowl"] and (tmp_path / "store" / INDEX_CACHE).exists()
        index = question_index(store)
        assert len(index.spans) == 5 and index.last == ["urn:rsk:run:ix/step/4"]
        assert ("urn:rsk:run:ix/step/2", "hasDestination", "urn:rsk:run:ix/entity/centric_bowl") in index.roles.roles
        cached = StepIndex.load(tmp_path / "store" / INDEX_CACHE, store_stamp(tmp_path / "store"))
        assert cached is not None and sorted(cached.spans) == sorted(index.spans)
        assert sorted(cached.roles.roles) == sorted(index.roles.roles) and cached.roles.classes == index.roles.classes
        assert StepIndex.load(tmp_path / "store" / INDEX_CACHE, "another stamp") is None
    finally:
        store.close()
    again = open_store(tmp_path / "store", read_only=True)  # a new reader loads the file
    try:
        assert ask(again, question).rows == built.rows
    finally:
        again.close()


def test_many_bound_steps_are_asked_in_batches_with_the_same_answer(store, monkeypatch):
    import rsk.kb.episodes.question as question

    whole = ask(store, "what did the wam grasp?")
    monkeypatch.setattr(question, "BATCH", 1)  # one step a query
    batched = ask(store, "what did the wam grasp?")
    assert len(whole.steps_bound) > 1 and batched.rows == whole.rows
    assert [r[1] for r in batched.rows] == sorted(r[1] for r in batched.rows)


def test_an_expected_agent_that_never_acted_is_asked_for_by_its_word(tmp_path):
    """Beside a WAM, after the human pointed and withdrew, the WAM is expected to start. It has not acted
    in the run, so no graph types it: the question finds it by the word its entity is named by (and
    the human, who is not expected, gets no answer)."""
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    path = tmp_path / "store"
    with DynamicGraph(path, base="urn:rsk:run:cell/") as dg:
        script = ["human empty_move"] * 3 + ["human point glass_cup"] * 3 + ["human empty_move"] * 3
        for k, caption in enumerate(script):
            dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.95)
    cell = with_episodes(path, causal=False, workcell=("human", "wam")).store
    wam = ask(cell, "what will the wam do next?")
    assert [r[0] for r in wam.rows] == ["wam empty_move"]
    assert "wam empty_move" in ask(cell, "what will the robot do next?").values  # a class: the WAM is a robot
    assert not ask(cell, "what will the human do next?").rows
    assert ask(cell, "what happens next?").values == wam.values
