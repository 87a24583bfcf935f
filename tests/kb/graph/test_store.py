"""Stores and serialisation: round trips through every format, bad files, locked stores,
query time-outs, and endpoints that refuse or never answer."""
from __future__ import annotations

import socket
import time

import pytest
import pyoxigraph as ox
from rdflib import Namespace

from rsk.errors import GraphLoadError, QueryError, StoreError
from rsk.kb.graph.backends.embedded import INDEX_CACHE
from rsk.kb.graph.backends.remote import RemoteStore, endpoints_for
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.sources import serialize
from rsk.kb.graph.store import EMIT_FORMATS, Store, open_store
from rsk.kb.rdf import nt_double, nt_string


def read_store(spec):
    return open_store(spec, read_only=True)


RS = Namespace("https://w3id.org/rsk/onto#")
STREAM = ["none", "wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl",
          'human hold plastic_bottle with water', "wam release glass_cup", "not a sentence at all"]
EXT = {"ttl": "ttl", "trig": "trig", "nquads": "nq", "nt": "nt", "json-ld": "jsonld"}
CLIPS = f"""SELECT ?c ?s ?e WHERE {{ ?c a <{RS.Clip}> ; <{RS.startSeconds}> ?s ; <{RS.endSeconds}> ?e }} ORDER BY ?s"""
LINKS = f"SELECT DISTINCT ?ev ?c WHERE {{ {{ ?ev <{RS.observedIn}> ?c }} UNION {{ GRAPH ?g {{ ?ev <{RS.observedIn}> ?c }} }} }} ORDER BY ?ev"


@pytest.fixture(scope="module")
def original() -> Store:
    dg = DynamicGraph(None, base="urn:rsk:run:rt/")
    for k, text in enumerate(STREAM):
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0, confidence=0.8, token_probs=[0.5, 0.25])
    return dg.store


def canonical(quads) -> set:
    """Quads with blank nodes canonically relabelled: equal sets <=> isomorphic datasets."""
    if isinstance(quads, Store):
        quads = ox.parse(quads.dump(), ox.RdfFormat.N_QUADS)
    ds = ox.Dataset(quads)
    ds.canonicalize(ox.CanonicalizationAlgorithm.UNSTABLE)
    return set(ds)


@pytest.mark.parametrize("fmt", EMIT_FORMATS)
def test_round_trip_keeps_every_clip_and_time(original, fmt, tmp_path):
    path = tmp_path / f"g.{EXT[fmt]}"
    path.write_bytes(serialize(original, fmt))
    back = read_store(path)
    assert back.query(CLIPS).values() == original.query(CLIPS).values()
    assert back.query(LINKS).values() == original.query(LINKS).values()
    if fmt in ("trig", "nquads"):  # named graphs kept: the datasets are isomorphic
        assert canonical(original) == canonical(back)
    else:  # flattened: the same triples, all in the default graph
        flat = {ox.Quad(q.subject, q.predicate, q.object) for q in ox.parse(original.dump(), ox.RdfFormat.N_QUADS)}
        assert canonical(flat) == canonical(back)
        assert all(g is None for *_, g in back.quads())


def test_malformed_turtle_names_the_line(tmp_path):
    bad = tmp_path / "bad.ttl"
    bad.write_text("@prefix rs: <https://w3id.org/rsk/onto#> .\n<urn:a> a rs:Clip .\n<urn:b> rs:x \"open .\n")
    with pytest.raises(GraphLoadError, match=r"bad\.ttl:3"):
        read_store(bad)


def test_malformed_trig_names_the_line(tmp_path):
    bad = tmp_path / "bad.trig"
    bad.write_text("<urn:g> {\n<urn:a> <urn:p> <urn:o> .\n<urn:a> <urn:p> .\n}\n")
    with pytest.raises(GraphLoadError, match=r"bad\.trig:3"):
        read_store(bad)


def test_missing_and_unknown_sources(tmp_path):
    with pytest.raises(GraphLoadError, match="no such file"):
        read_store(tmp_path / "nope.trig")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("hi")
    with pytest.raises(GraphLoadError, match="not an rsk/Oxigraph store"):
        read_store(tmp_path / "junk")
    with pytest.raises(StoreError, match="not an rsk/Oxigraph store"):
        open_store(tmp_path / "junk")
    with pytest.raises(StoreError, match="is a file"):
        open_store(tmp_path / "junk" / "notes.txt")


def test_locked_store(tmp_path):
    first = open_store(tmp_path / "s")
    first.write("<urn:a> <urn:p> <urn:o> .\n")
    with pytest.raises(StoreError, match="locked by another process"):
        open_store(tmp_path / "s")
    # readers are not blocked by the writer
    assert len(read_store(tmp_path / "s").query("SELECT * WHERE { ?s ?p ?o }").rows) == 1
    first.close()


def test_store_survives_reopen(tmp_path):
    dg = DynamicGraph(tmp_path / "s", base="urn:rsk:run:re/")
    dg.add_clip("wam grasp glass_cup", 0, 29, 30.0)
    dg.close()
    again = open_store(tmp_path / "s")
    assert again.query(CLIPS).values()[0][0] == "urn:rsk:run:re/clip/0"


def test_query_timeout_stops(original):
    heavy = "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l }"
    t = time.perf_counter()
    with pytest.raises(QueryError, match="past --timeout 0.2"):
        original.query(heavy, timeout=0.2)
    assert time.perf_counter() - t < 2


def test_query_syntax_error_has_position(original):
    with pytest.raises(QueryError, match=r"^query:2:\d+: "):
        original.query("SELECT ?x WHERE {\n  ?x ?y }")


def test_string_escaping_round_trips():
    store = open_store(None)
    text = 'a "quoted" \\ back\nslash\ttab \x01'
    store.write(f"<urn:a> <urn:p> {nt_string(text)} .\n")
    assert store.query("SELECT ?o WHERE { ?s ?p ?o }").values() == [(text,)]


@pytest.mark.parametrize("url,query,update", [
    ("http://h:7878", "http://h:7878/query", "http://h:7878/update"),
    ("http://h:7878/query", "http://h:7878/query", "http://h:7878/update"),
    ("http://h:3030/ds/query", "http://h:3030/ds/query", "http://h:3030/ds/update"),
    ("http://h:8890/sparql", "http://h:8890/sparql", "http://h:8890/sparql"),
    ("http://h:3030/ds", "http://h:3030/ds/query", "http://h:3030/ds/update"),
])
def test_endpoint_urls(url, query, update):
    e = endpoints_for(url)
    assert (e.query, e.update) == (query, update)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_refused_endpoint_retries_then_fails():
    store = RemoteStore(f"http://127.0.0.1:{free_port()}", retries=2, backoff=0.01, timeout=1)
    t = time.perf_counter()
    with pytest.raises(StoreError, match="after 3 tries.*nothing of this request was written"):
        store.write("<urn:a> <urn:p> <urn:o> .\n")
    assert time.perf_counter() - t < 3
    with pytest.raises(GraphLoadError, match="after 3 tries"):
        store.query("SELECT * WHERE { ?s ?p ?o }")


def test_silent_endpoint_times_out():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)  # accepts connections, never answers
    port = server.getsockname()[1]
    try:
        store = RemoteStore(f"http://127.0.0.1:{port}", retries=1, backoff=0.01, timeout=0.3)
        t = time.perf_counter()
        with pytest.raises(StoreError, match="after 2 tries"):
            store.write("<urn:a> <urn:p> <urn:o> .\n")
        assert time.perf_counter() - t < 3
    finally:
        server.close()


def test_failed_remote_write_keeps_clip_number():
    dg = DynamicGraph(RemoteStore(f"http://127.0.0.1:{free_port()}", retries=0, timeout=0.5),
                      )
    with pytest.raises(StoreError):
        dg.add_clip("wam grasp glass_cup", 0, 29, 30.0)
    assert dg.clips_written == 0


def test_time_index_cache_in_store_dir(tmp_path, monkeypatch):
    from rsk.kb.graph.backends.memory import MemoryStore

    path = tmp_path / "s"
    dg = DynamicGraph(path, base="urn:rsk:run:cache/")
    for k in range(5):
        dg.add_clip("wam grasp glass_cup", 15 * k, 15 * k + 29, 30.0)
    dg.close()
    first = read_store(path).index
    assert (path / INDEX_CACHE).exists() and len(first) == 5
    built = []
    real = MemoryStore._build_index
    monkeypatch.setattr(MemoryStore, "_build_index", lambda self: built.append(1) or real(self))
    again = read_store(path).index  # from the cache file: no scan
    assert built == [] and again.clips == first.clips and again.starts == first.starts
    dg = DynamicGraph(path, base="urn:rsk:run:cache/")  # the store changes: the cache is stale
    dg.add_clip("wam release glass_cup", 75, 104, 30.0)
    dg.close()
    fresh = read_store(path).index
    assert built == [1] and len(fresh) == 6 and fresh.clips[-1].endswith("clip/5")
    (path / INDEX_CACHE).write_bytes(b"garbage")  # a damaged cache is ignored
    assert len(read_store(path).index) == 6


def test_store_locked_by_another_process(tmp_path):
    import subprocess
    import sys

    first = open_store(tmp_path / "s")
    first.write("<urn:a> <urn:p> <urn:o> .\n")
    code = ("import sys\nfrom rsk.errors import StoreError\nfrom rsk.kb.graph.store import open_store\n"
            "try:\n    open_store(sys.argv[1])\nexcept StoreError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "s")], capture_output=True, text=True, timeout=60)
    assert "locked by another process" in out.stdout, out.stderr
    first.close()


@pytest.mark.parametrize("value, lex", [(0.0, "0.0"), (1.5, "1.5"), (74 / 30, repr(74 / 30)), (3, "3.0"),
                                        (float("nan"), "NaN"), (float("inf"), "INF"), (float("-inf"), "-INF")])
def test_nt_double_writes_xsd_lexical_forms_that_read_back(value, lex):
    text = nt_double(value)
    assert text == f'"{lex}"^^<http://www.w3.org/2001/XMLSchema#double>'
    back = next(iter(ox.parse(f"<urn:s> <urn:p> {text} .".encode(), ox.RdfFormat.N_TRIPLES))).object
    assert back.value == lex


def test_token_probabilities_are_the_json_list():
    import json

    from rsk.kb.graph.dynamic_graph import _probabilities

    for probs in ([0.95, 0.9, 0.97, 0.92], [], [1], [1e-20, 0.1 + 0.2], [float("nan")]):
        assert _probabilities(probs) == nt_string(json.dumps([float(p) for p in probs]))
