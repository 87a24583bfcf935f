"""`sparql()`: read-only by default, SERVICE refused, errors with a position, time windows via ?g."""
from __future__ import annotations

import pytest

from rsk.errors import QueryError, UsageError
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.sources import is_update, sparql
from rsk.kb.graph.store import Store, open_store

RS = "https://w3id.org/rsk/onto#"
STREAM = ["none", "wam grasp glass_cup", "wam grasp glass_cup",
          "wam pour cold_water from glass_cup to centric_bowl", "wam release glass_cup", "none"]
TYPES = f"SELECT DISTINCT ?t WHERE {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }} ORDER BY ?t"


@pytest.fixture(scope="module")
def store() -> Store:
    dg = DynamicGraph(None, base="urn:rsk:run:q/")
    for k, text in enumerate(STREAM):  # clip k covers [0.5 k, 0.5 k + 0.9667]
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0)
    return dg.store


def local(rows):
    return [r[0].rsplit("#", 1)[-1] for r in rows]


def test_between_binds_the_clip_graphs(store):
    assert local(sparql(store, TYPES, between=(1.6, 1.9)).values()) == ["Grasping", "Pouring"]
    assert local(sparql(store, TYPES, at=0.2).values()) == ["NoAction"]
    assert local(sparql(store, TYPES, at=0.7).values()) == ["Grasping", "NoAction"]
    assert sparql(store, TYPES, between=(100, 200)).rows == []
    assert len(sparql(store, TYPES).rows) == 4


def test_between_equals_a_filter_scan(store):
    scan = f"""SELECT DISTINCT ?t WHERE {{ ?g <{RS}startSeconds> ?s ; <{RS}endSeconds> ?e
        FILTER(?s <= 1.2 && ?e >= 1.0) GRAPH ?g {{ ?ev <{RS}observedIn> ?g ; a ?t }} }} ORDER BY ?t"""
    assert sparql(store, TYPES, between=(1.0, 1.2)).values() == sparql(store, scan).values()


def test_flattened_graph_uses_observed_in(store, tmp_path):
    from rsk.kb.graph.sources import serialize

    (tmp_path / "flat.ttl").write_bytes(serialize(store, "ttl"))
    flat = open_store(tmp_path / "flat.ttl", read_only=True)
    q = f"SELECT DISTINCT ?t WHERE {{ ?e <{RS}observedIn> ?g ; a ?t }} ORDER BY ?t"
    assert local(sparql(flat, q, at=2.6).values()) == ["NoAction", "Releasing"]


@pytest.mark.parametrize("update", [
    "INSERT DATA { <urn:a> <urn:b> <urn:c> }",
    "PREFIX rs: <https://w3id.org/rsk/onto#>\nDELETE WHERE { ?s ?p ?o }",
    "# a comment\nCLEAR ALL",
    "WITH <urn:g> DELETE { ?s ?p ?o } WHERE { ?s ?p ?o }",
])
def test_updates_are_refused(store, update):
    assert is_update(update)
    before = len(store)
    with pytest.raises(QueryError, match="--allow-update"):
        sparql(store, update)
    assert len(store) == before


def test_not_updates():
    assert not is_update("SELECT * WHERE { ?s <urn:insert> 'DELETE' }")
    assert not is_update("PREFIX insert: <urn:x#> ASK { ?s insert:p ?o }")


def test_update_allowed_on_a_store():
    s = open_store(None)
    with pytest.raises(UsageError, match="saved file would be lost"):
        sparql(s, "INSERT DATA { <urn:a> <urn:b> <urn:c> }", allow_update=True)


def test_update_allowed_on_a_store_dir(tmp_path):
    s = open_store(tmp_path / "s")
    assert sparql(s, "INSERT DATA { GRAPH <urn:g> { <urn:a> <urn:b> <urn:c> } }", allow_update=True) is None
    assert len(s) == 1


def test_service_refused(store):
    q = "SELECT * WHERE { SERVICE <http://example.org/sparql> { ?s ?p ?o } }"
    with pytest.raises(QueryError, match="--allow-service"):
        sparql(store, q)
    assert not is_update(q)
    # the word inside a string, a variable or a prefixed name is not a SERVICE call
    assert sparql(store, "SELECT * WHERE { ?s ?p 'SERVICE' }").rows == []
    assert sparql(store, "PREFIX ex: <urn:x#> SELECT ?service WHERE { ?service ex:service ?o }").rows == []


def test_syntax_error_has_position(store):
    with pytest.raises(QueryError, match=r"^query:3:"):
        sparql(store, "SELECT ?x\nWHERE {\n  ?x ?y . }")


def test_window_needs_g_and_one_window(store):
    with pytest.raises(UsageError, match=r"\?g"):
        sparql(store, "SELECT * WHERE { ?s ?p ?o }", at=1.0)
    with pytest.raises(UsageError, match="not both"):
        sparql(store, TYPES, at=1.0, between=(0, 1))
    with pytest.raises(UsageError, match="end is before"):
        sparql(store, TYPES, between=(2, 1))
