"""Queries that crash an engine are refused before it sees them (issue 18, case 1), in `rsk sparql`.

Oxigraph overflows its stack on deeply nested or very long queries (a segfault: exit 139 and not a
word). kb.graph.sparql_limits measures a query first; at the limits the engine is known to survive.
"""
from __future__ import annotations

import pytest

from rsk.errors import QueryError
from rsk.kb.graph.sparql_limits import MAX_DEPTH, MAX_ELEMENTS, check_query, measure
from tests._proc import run_rsk, within_limits
from tests.conftest import ROOT

DEMO = ROOT / "examples" / "demo_graph.trig"


def nested_groups(n: int) -> str:
    return "SELECT * WHERE " + "{ " * n + "?s ?p ?o" + " }" * n


# Shapes that each crashed the Oxigraph 0.5.13 server (2 MB thread stacks) at the size given.
HOSTILE = {
    "5,000 nested groups (the issue's deep.rq)": nested_groups(5000),
    "250 nested FILTER EXISTS": "SELECT * WHERE { ?s ?p ?o " + "FILTER EXISTS { ?s ?p ?o " * 250 + "}" * 250 + " }",
    "250 nested function calls": "SELECT * WHERE { ?s ?p ?o FILTER(" + "STR(" * 250 + "?o" + ")" * 250 + ") }",
    "1,000 BINDs": "SELECT * WHERE { ?s ?p ?o " + " ".join(f"BIND(1 AS ?b{i})" for i in range(1000)) + " }",
    "4,000 || terms": "SELECT * WHERE { ?s ?p ?o FILTER(" + " || ".join(["?o"] * 4000) + ") }",
    "4,000 triple patterns": "SELECT * WHERE { " + " . ".join(f"?s <urn:p> ?o{i}" for i in range(4000)) + " }",
    "2,000 UNIONs": "SELECT * WHERE { " + " UNION ".join(["{ ?s ?p ?o }"] * 2000) + " }",
}


@pytest.mark.parametrize("name", HOSTILE)
def test_rsk_sparql_refuses_a_query_that_crashes_the_engine(tmp_path, name):
    query = tmp_path / "hostile.rq"
    query.write_text(HOSTILE[name])
    run = run_rsk("sparql", DEMO, "--file", query)
    assert run.code == 2, (run.code, run.err[-300:])
    assert run.one_line and "over the limit" in run.err
    assert within_limits(run)


def test_a_query_at_the_limits_runs(tmp_path):
    """The engine survives the deepest and longest queries the check lets through."""
    at_limit = ("SELECT * WHERE { ?s ?p ?o FILTER(" + "STR(" * (MAX_DEPTH - 3) + "?o" + ")" * (MAX_DEPTH - 3)
                + ") " + " ".join(f"OPTIONAL {{ ?s <urn:p{i}> ?x{i} }}" for i in range(20)) + " } LIMIT 1")
    shape = measure(at_limit)
    assert shape.depth <= MAX_DEPTH and shape.elements <= MAX_ELEMENTS
    chain = "SELECT * WHERE { " + "{ " * (MAX_DEPTH - 2) + "?s ?p ?o FILTER(" + " || ".join(
        ["?o"] * (MAX_ELEMENTS // 2 - 2 * MAX_DEPTH)) + ")" + " }" * (MAX_DEPTH - 2) + " } LIMIT 1"
    assert measure(chain).elements <= MAX_ELEMENTS
    for i, text in enumerate((at_limit, chain)):
        (tmp_path / f"q{i}.rq").write_text(text)
        run = run_rsk("sparql", DEMO, "--file", tmp_path / f"q{i}.rq", "--emit", "csv")
        assert run.code == 0, run.err[-300:]


def test_values_rows_are_data_not_nesting():
    rows = " ".join(f"(<urn:v{i}> {i})" for i in range(20000))
    shape = check_query(f"SELECT * WHERE {{ VALUES (?x ?n) {{ {rows} }} ?x ?p ?o }}")
    assert shape.elements < 20


@pytest.mark.parametrize("text, words", [
    ("SELECT * WHERE { SERVICE <http://127.0.0.1:9/> { ?s ?p ?o } }", "SERVICE"),
    ("SELECT * WHERE { ?s ?p ?o }\x00", "NUL"),
    ("SELECT * WHERE { ?s ?p '" + "x" * (1 << 20) + "' }", "bytes, over the limit"),
])
def test_other_refusals(text, words):
    with pytest.raises(QueryError, match=words):
        check_query(text)


def test_strings_iris_and_comments_do_not_count():
    text = 'SELECT * WHERE { ?s ?p "{{{{((((" . ?s <urn:a/b/c/d/e> ?o # {{{{{ ((((( || && \n}'
    assert measure(text).depth == 1
    assert check_query(text).elements < 10
    assert check_query("SELECT ?service WHERE { ?service ?p ?o }")  # a variable named service is fine


def test_binary_query_file_is_one_line(tmp_path):
    query = tmp_path / "binary.rq"
    query.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    run = run_rsk("sparql", DEMO, "--file", query)
    assert run.code == 2 and run.one_line and "not a SPARQL text file" in run.err
