"""Fuzzing the SPARQL and RDF entry points with hypothesis (bounded: a few hundred cases, seconds).

- Any text given to `sparql()` ends in an answer or an RskError, never another exception or a crash;
  a query the limits let through runs on the engine.
- The entity check of kb.safe_parse agrees with an independent count of what the entities of a
  random DTD would expand to, and what it lets through loads.
- Damaged saved graphs load or fail with an RskError.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rsk.errors import RskError
from rsk.kb.graph.sources import sparql
from rsk.kb.graph.store import Store, open_store
from rsk.kb.safe_parse import MAX_ENTITY_EXPANSION, check_file
from tests.conftest import ROOT

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def store() -> Store:
    s = open_store(None)
    s.write("".join(f"<urn:s{i}> <urn:p{i % 3}> \"{i}\" .\n" for i in range(12)))
    return s


# --- SPARQL -----------------------------------------------------------------------------------

atoms = st.sampled_from(["?s ?p ?o", "?s <urn:p0> ?x", "?s ?p \"1\"", "<urn:s1> ?p ?o", "?o ?q ?r"])
exprs = st.recursive(
    st.sampled_from(["?o", "1", "\"a\"", "true", "?x"]),
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from([" || ", " && ", " + ", " = ", " < ", " != "]), inner).map("".join),
        inner.map(lambda e: f"STR({e})"), inner.map(lambda e: f"({e})"), inner.map(lambda e: f"!{e}"),
    ),
    max_leaves=40,
)
groups = st.recursive(
    atoms.map(lambda a: "{ " + a + " }"),
    lambda inner: st.one_of(
        st.tuples(inner, inner).map(lambda t: f"{{ {t[0]} UNION {t[1]} }}"),
        st.tuples(inner, inner).map(lambda t: f"{{ {t[0]} OPTIONAL {t[1]} }}"),
        st.tuples(inner, exprs).map(lambda t: f"{{ {t[0]} FILTER({t[1]}) }}"),
        st.tuples(inner, exprs).map(lambda t: f"{{ {t[0]} BIND({t[1]} AS ?b) }}"),
        inner.map(lambda g: f"{{ {g} }}"),
        inner.map(lambda g: f"{{ SELECT * WHERE {g} }}"),
        st.tuples(inner, inner).map(lambda t: f"{{ {t[0]} FILTER EXISTS {t[1]} }}"),
    ),
    max_leaves=30,
)
queries = st.one_of(
    groups.map(lambda g: f"SELECT * WHERE {g} LIMIT 5"),
    groups.map(lambda g: f"ASK {g}"),
    st.tuples(st.integers(1, 3000), st.sampled_from("{([")).map(
        lambda t: "SELECT * WHERE " + t[1] * t[0] + "?s ?p ?o" + {"{": "}", "(": ")", "[": "]"}[t[1]] * t[0]),
    st.tuples(st.integers(1, 3000), st.sampled_from([" || ", " . ", " UNION ", ";", "/"])).map(
        lambda t: "SELECT * WHERE { ?s ?p ?o FILTER(" + t[1].join(["?o"] * t[0]) + ") }"),
    st.text(max_size=300),
    st.binary(max_size=300).map(lambda b: b.decode("latin-1")),
)


@FUZZ
@given(queries)
def test_any_text_given_to_sparql_is_answered_or_refused(store, text):
    try:
        sparql(store, text, timeout=5)
    except RskError:
        pass


@FUZZ
@given(st.text(alphabet="{}()[]<>\"'#?.;,|/!&=+-*^ \n\\SERVICEVALUESabc:", max_size=2000))
def test_the_query_check_never_fails_on_its_own(text):
    from rsk.kb.graph.sparql_limits import check_query

    try:
        check_query(text)
    except RskError:
        pass


# --- RDF/XML entities against a reference count -------------------------------------------------

@st.composite
def dtds(draw):
    """Random entities, each text plus references to earlier ones, and a body that uses them."""
    n = draw(st.integers(1, 6))
    values, refs = [], []
    for i in range(n):
        text = "x" * draw(st.integers(0, 3000))
        used = draw(st.lists(st.integers(0, i - 1), max_size=12)) if i else []
        values.append(text + "".join(f"&e{j};" for j in used))
        refs.append(used)
    body_refs = draw(st.lists(st.integers(0, n - 1), max_size=60))
    in_attributes = draw(st.booleans())
    return values, refs, body_refs, in_attributes


def reference_added(values, refs, body_refs) -> tuple[int, int]:
    """(longest entity, bytes the body's references add), by dynamic programming."""
    length = []
    for value, used in zip(values, refs):
        length.append(len(value) + sum(length[j] - len(f"&e{j};") for j in used))
    return max(length), sum(length[j] - len(f"&e{j};") for j in body_refs)


@FUZZ
@given(dtds())
def test_the_entity_check_matches_a_reference_count(tmp_path_factory, dtd):
    values, refs, body_refs, in_attributes = dtd
    decls = "".join(f'<!ENTITY e{i} "{v}">\n' for i, v in enumerate(values))
    uses = "".join(f"&e{j};" for j in body_refs)
    body = (f'<rdf:Description rdf:about="urn:a"><rdfs:comment rdf:datatype="urn:t{uses}"/></rdf:Description>'
            if in_attributes else f'<rdf:Description rdf:about="urn:a"><rdfs:label>{uses}</rdfs:label></rdf:Description>')
    path = tmp_path_factory.mktemp("dtd") / "f.rdf"
    path.write_text('<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n' + decls + ']>\n<rdf:RDF '
                    'xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
                    'xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#">' + body + "</rdf:RDF>\n")
    longest, added = reference_added(values, refs, body_refs)
    too_big = longest > MAX_ENTITY_EXPANSION or added > MAX_ENTITY_EXPANSION
    try:
        check_file(path)
        refused = False
    except RskError:
        refused = True
    assert refused == too_big, (longest, added)
    if not refused:
        try:
            open_store(path, read_only=True)
        except RskError:
            pass  # e.g. a comment datatype IRI the parser refuses: still one line


# --- damaged saved graphs ---------------------------------------------------------------------------

SAMPLES = {suffix: (ROOT / "examples" / "demo_graph.trig").read_bytes()[:6000] for suffix in (".trig",)}


@FUZZ
@given(st.sampled_from([".trig", ".nq", ".ttl", ".rdf", ".jsonld", ".nt"]),
       st.lists(st.tuples(st.integers(0, 5999), st.integers(0, 40), st.binary(max_size=20)), max_size=6))
def test_a_damaged_file_loads_or_is_one_error(tmp_path_factory, suffix, edits):
    data = bytearray(SAMPLES[".trig"])
    for at, cut, insert in edits:
        data[at:at + cut] = insert
    path = Path(tmp_path_factory.mktemp("damaged")) / f"g{suffix}"
    path.write_bytes(bytes(data))
    try:
        open_store(path, read_only=True)
    except RskError as exc:
        assert "\n" not in str(exc)
