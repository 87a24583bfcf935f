"""Allen's 13 relations: one canonical case each, the SPARQL filters agree, `during` is scoped."""
from __future__ import annotations

import random

import pyoxigraph as ox
import pytest

from rsk.kb.graph.allen import Allen, Interval, holds, holds_during, relation, sparql_filter, within

Y = Interval(10, 20)
CASES = {
    Allen.BEFORE: Interval(0, 5),
    Allen.AFTER: Interval(25, 30),
    Allen.MEETS: Interval(5, 10),
    Allen.MET_BY: Interval(20, 25),
    Allen.OVERLAPS: Interval(5, 15),
    Allen.OVERLAPPED_BY: Interval(15, 25),
    Allen.STARTS: Interval(10, 15),
    Allen.STARTED_BY: Interval(10, 25),
    Allen.DURING: Interval(12, 18),
    Allen.CONTAINS: Interval(5, 25),
    Allen.FINISHES: Interval(15, 20),
    Allen.FINISHED_BY: Interval(5, 20),
    Allen.EQUALS: Interval(10, 20),
}


def test_thirteen_relations():
    assert set(CASES) == set(Allen) and len(Allen) == 13


@pytest.mark.parametrize("rel", list(Allen), ids=lambda r: r.value)
def test_each_relation_exactly_once(rel):
    x = CASES[rel]
    assert relation(x, Y) is rel
    assert [r for r in Allen if holds(r, x, Y)] == [rel]
    assert relation(Y, x) is rel.inverse


@pytest.mark.parametrize("rel", list(Allen), ids=lambda r: r.value)
def test_sparql_filter_agrees(rel):
    """Each FILTER, run by Oxigraph over all 13 cases, selects exactly the case it names."""
    values = " ".join(f"({c.start}e0 {c.end}e0 {Y.start}e0 {Y.end}e0 \"{name.value}\")" for name, c in CASES.items())
    q = f"SELECT ?name WHERE {{ VALUES (?xs ?xe ?ys ?ye ?name) {{ {values} }} FILTER({sparql_filter(rel)}) }}"
    names = [s["name"].value for s in ox.Store().query(q)]
    assert names == [rel.value]


def test_sparql_filter_random_intervals():
    rng = random.Random(4)
    pairs = []
    for _ in range(200):
        a, b, c, d = (rng.randint(0, 6) for _ in range(4))
        x, y = Interval(min(a, b), max(a, b) + 1), Interval(min(c, d), max(c, d) + 1)
        pairs.append((x, y))
    values = " ".join(f"({x.start} {x.end} {y.start} {y.end} {i})" for i, (x, y) in enumerate(pairs))
    store = ox.Store()
    for rel in Allen:
        q = f"SELECT ?i WHERE {{ VALUES (?xs ?xe ?ys ?ye ?i) {{ {values} }} FILTER({sparql_filter(rel)}) }}"
        got = {int(s["i"].value) for s in store.query(q)}
        assert got == {i for i, (x, y) in enumerate(pairs) if holds(rel, x, y)}, rel


def test_during_is_scoped_to_the_fact():
    fact = Interval(3, 5)  # seen in clips covering [3, 5]
    assert holds_during(fact, Interval(3.5, 4.5))
    assert holds_during(fact, Interval(3, 5))  # the whole stretch
    assert holds_during(fact, Interval(4, 4))  # a point inside
    # out of scope: KnowRob answers yes to these because the intervals overlap; they must be no
    assert not holds_during(fact, Interval(4, 6))
    assert not holds_during(fact, Interval(2, 4))
    assert not holds_during(fact, Interval(0, 10))
    assert not holds_during(fact, Interval(6, 7))


def test_within_is_the_union_of_four_relations():
    for rel, x in CASES.items():
        assert within(x, Y) == (rel in (Allen.DURING, Allen.STARTS, Allen.FINISHES, Allen.EQUALS))


def test_interval_must_not_end_before_start():
    with pytest.raises(ValueError):
        Interval(2, 1)
