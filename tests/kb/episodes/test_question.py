"""Questions in controlled English compiled to SPARQL and answered over the steps."""
from __future__ import annotations

import pytest

from rsk.kb.episodes.episode import with_episodes
from rsk.kb.episodes.question import QuestionError, ask, compile_question

from tests.conftest import ROOT


@pytest.fixture(scope="module")
def store():
    return with_episodes(ROOT / "examples" / "demo_graph.trig", causal=False).store


@pytest.mark.parametrize("question, answer", [
    ("what did the wam pour into the centric_bowl?", ["cold_water"]),
    ("who grasped the cup?", ["wam"]),  # a class stands for its subclasses: glass_cup is a cup
    ("what did the wam grasp?", ["glass_cup", "plastic_bottle"]),
    ("which container did the wam pour cold_milk from?", ["plastic_bottle"]),
    ("what was the wam holding at 4.5 s?", ["glass_cup"]),
    ("what is in the centric_mug now?", ["cold_milk"]),
    ("what happened after the wam grasped the glass cup?", ["wam hold glass_cup with cold_water"]),
])
def test_answers(store, question, answer):
    assert ask(store, question).values == answer


def test_counts_durations_and_intervals(store):
    a = ask(store, "how many times did the wam grasp?")
    assert a.summary == "2 times" and [r[1] < r[2] for r in a.rows] == [True, True]
    assert ask(store, "how long did the wam pour cold_water?").summary.endswith("s in all")
    assert "clips" in ask(store, "when did the wam grasp the glass_cup?").json()
    assert ask(store, "when did the wam grasp the glass_cup?").csv().startswith("agent,from (s),to (s),step,clips")


def test_unknown_words_get_suggestions_and_unknown_forms_the_list():
    with pytest.raises(QuestionError, match="did you mean glass_cup"):
        compile_question("when did the wam grasp the glas cup?")
    with pytest.raises(QuestionError, match="the forms are: who <verb> <object>"):
        compile_question("why did the wam grasp the glass_cup?")


def test_time_questions_bind_the_steps_in_range(store):
    a = ask(store, "what was the wam holding at 4.5 s?")
    assert a.steps_bound and "VALUES ?step" in a.question.sparql
