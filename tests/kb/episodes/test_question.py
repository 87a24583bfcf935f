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
