"""Files rsk writes for itself and reads back are untrusted input (issue 18 audit after the merges):
the time index and the step index beside a store (a store folder can come from someone else), the
ontology index JSON and the reasoner's report in the user cache. A damaged, forged or linked file is
rebuilt and replaced: never a traceback, never a wrong answer, never a query rewritten by what the
file names, and never a write through a link planted in the folder.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import struct
from pathlib import Path

import pytest

from rsk.kb.cachefile import is_iri, read_json, write_atomic
from rsk.kb.episodes.question import INDEX_CACHE as STEP_CACHE
from rsk.kb.episodes.question import StepIndex
from rsk.kb.graph.backends.embedded import INDEX_CACHE as TIME_CACHE
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex, store_stamp
from tests._proc import run_rsk
from tests.conftest import ROOT

DEMO = ROOT / "examples" / "demo_graph.trig"
QUESTION = "what did the wam pour into the glass_cup?"
IN_WINDOW = "SELECT (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } }"
# what a forged index names to rewrite a query it is pasted into as <clip> or <step>
INJECTED = "urn:x> } FILTER(false) VALUES ?z { <urn:y"


@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    """The demo run as a store with its steps and both index files written."""
    store = tmp_path_factory.mktemp("cache") / "demo.store"
    for argv in (["merge", DEMO, "-o", store], ["episodes", store, "--write"],
                 ["ask", store, QUESTION], ["sparql", store, IN_WINDOW, "--between", "0", "5"]):
        run = run_rsk(*argv, cpu=120, memory=4 << 30)
        assert run.code == 0, run.err
    assert (store / STEP_CACHE).is_file() and (store / TIME_CACHE).is_file()
    return store


def copy_of(store: Path, tmp_path: Path) -> Path:
    """A copy with the same file times, so its stamp matches and the index files are read."""
    copy = tmp_path / "copy.store"
    shutil.copytree(store, copy)
    assert store_stamp(copy) == store_stamp(store)
    return copy


def answers(store: Path) -> tuple[str, str]:
    ask = run_rsk("ask", store, QUESTION, "--emit", "csv", cpu=120, memory=4 << 30)
    window = run_rsk("sparql", store, IN_WINDOW, "--between", "0", "5", "--emit", "csv", cpu=120, memory=4 << 30)
    assert ask.code == 0 and "Traceback" not in ask.err, ask.err[-600:]
    assert window.code == 0 and "Traceback" not in window.err, window.err[-600:]
    return ask.out, window.out


@pytest.fixture(scope="module")
def truth(demo_store, tmp_path_factory):
    return answers(copy_of(demo_store, tmp_path_factory.mktemp("truth")))


# --- the time index: rsk-time-index.bin -----------------------------------------------------------

def time_index_variants(data: bytes) -> dict[str, bytes]:
    magic = b"RSK-TIME-INDEX 1\n"
    end = data.index(b"\n", len(magic))
    header = json.loads(data[len(magic):end])
    n, body = header["n"], data[end + 1:]
    clips = body[16 * n:].decode().split("\n")

    def with_header(**fields) -> bytes:
        return magic + json.dumps({**header, **fields}).encode() + b"\n" + body

    return {
        "garbage": b"\x00\xff" * 100,
        "header a list": magic + b"[1]\n" + body,
        "no count": magic + json.dumps({"stamp": header["stamp"]}).encode() + b"\n" + body,
        "count a string": with_header(n="57"),
        "negative count": with_header(n=-1),
        "count too big": with_header(n=10 ** 9),
        "longest a string": with_header(longest="x"),
        "not UTF-8": data[:-2] + b"\xff\xfe",
        "NaN starts": magic + json.dumps(header).encode() + b"\n" + struct.pack("d", float("nan")) * n + body[8 * n:],
        "a clip that rewrites the query": magic + json.dumps(header).encode() + b"\n" + body[:16 * n]
                                          + "\n".join([INJECTED] + clips[1:]).encode(),
    }


def test_a_forged_time_index_is_never_trusted(demo_store, tmp_path):
    stamp = store_stamp(demo_store)
    data = (demo_store / TIME_CACHE).read_bytes()
    real = TimeIndex.load(demo_store / TIME_CACHE, stamp)
    assert real is not None and len(real) == 57  # the real one is read
    for name, forged in time_index_variants(data).items():
        path = tmp_path / name
        path.write_bytes(forged)
        loaded = TimeIndex.load(path, stamp)
        if name == "longest a string":  # the longest clip is recomputed from the spans, never read
            assert loaded is not None and loaded.longest == real.longest
        else:
            assert loaded is None, name


@pytest.mark.slow
def test_rsk_sparql_between_on_a_store_with_a_forged_time_index(demo_store, tmp_path, truth):
    """Before: KeyError/TypeError tracebacks, and the injected clip gave 0 rows instead of 102."""
    variants = time_index_variants((demo_store / TIME_CACHE).read_bytes())
    for name in ("count a string", "a clip that rewrites the query", "NaN starts"):
        store = copy_of(demo_store, tmp_path / name.replace(" ", "-"))
        (store / TIME_CACHE).write_bytes(variants[name])
        run = run_rsk("sparql", store, IN_WINDOW, "--between", "0", "5", "--emit", "csv", cpu=120, memory=4 << 30)
        assert run.code == 0 and run.out == truth[1], (name, run.err[-500:])
        assert TimeIndex.load(store / TIME_CACHE, store_stamp(store)) is not None, "rebuilt and replaced"


# --- the step index: rsk-step-index.json ----------------------------------------------------------

def step_index_variants(good: dict) -> dict[str, str]:
    """Forged versions of a store folder's step index (its step table, as rsk writes it for a store folder)."""
    def edited(**fields) -> str:
        return json.dumps({**good, **fields})

    def table(**fields) -> str:
        return edited(table={**good["table"], **fields})

    t = good["table"]
    return {
        "garbage": "\x00 not json",
        "nested 100,000 deep": "[" * 100_000 + "]" * 100_000,
        "a list": "[1, 2]",
        "last a number": edited(last=5),
        "a table that is a list": edited(table=[1, 2]),
        "fewer texts than steps": table(texts=t["texts"][:-1]),
        "starts of strings": table(starts=[["a"] for _ in t["starts"]]),
        "infinite times": table(ends=[[1e400] for _ in t["ends"]]),
        "a shape out of range": table(shape_of=[len(t["shapes"])] * len(t["shape_of"])),
        "shape lines that do not parse": table(shapes=[[rep, ["<urn:a> <urn:b"]] for rep, _ in t["shapes"]]),
        "steps that rewrite the query": table(steps=[INJECTED for _ in t["steps"]]),
        "links that rewrite the query": table(follows=[[0, INJECTED, INJECTED]]),
    }


def plain_index_variants(good: dict) -> dict[str, str]:
    """Forged versions of the index without a step table (spans, types and roles, as for an endpoint)."""
    def edited(**fields) -> str:
        return json.dumps({**good, **fields})

    return {
        "classes a list": edited(classes=[1, 2]),
        "spans of strings": edited(spans=[[s[0], "a", "b"] for s in good["spans"]]),
        "short spans": edited(spans=[[s[0]] for s in good["spans"]]),
        "a role that is not one": edited(roles=[[r[0], "hasEverything", r[2]] for r in good["roles"]]),
        "infinite times": edited(spans=[[s[0], s[1], 1e400] for s in good["spans"]]),
        "steps that rewrite the query": edited(types=[[INJECTED, t[1]] for t in good["types"]]),
        "roles that rewrite the query": edited(roles=[[INJECTED, r[1], r[2]] for r in good["roles"]]),
    }


def test_a_forged_step_index_is_never_trusted(demo_store, tmp_path):
    from rsk.kb.graph.store import open_store

    stamp = store_stamp(demo_store)
    good = json.loads((demo_store / STEP_CACHE).read_text())
    assert good["table"] is not None and StepIndex.load(demo_store / STEP_CACHE, stamp) is not None
    plain = tmp_path / "plain.json"
    store = open_store(str(copy_of(demo_store, tmp_path / "copy")))
    StepIndex.from_store(store, table=False).save(plain, stamp)
    assert StepIndex.load(plain, stamp) is not None
    forged = {**step_index_variants(good),
              **{f"{k} (no table)": v for k, v in plain_index_variants(json.loads(plain.read_text())).items()}}
    for name, text in forged.items():
        path = tmp_path / "forged.json"
        path.write_text(text)
        assert StepIndex.load(path, stamp) is None, name


@pytest.mark.slow
def test_rsk_ask_on_a_store_with_a_forged_step_index(demo_store, tmp_path, truth):
    """Before: RecursionError and AttributeError tracebacks, and "no answer" (exit 1) when the index
    named steps that rewrote the question's query."""
    variants = step_index_variants(json.loads((demo_store / STEP_CACHE).read_text()))
    for name in ("nested 100,000 deep", "shape lines that do not parse", "steps that rewrite the query"):
        store = copy_of(demo_store, tmp_path / name.replace(" ", "-").replace(",", ""))
        (store / STEP_CACHE).write_text(variants[name])
        run = run_rsk("ask", store, QUESTION, "--emit", "csv", cpu=120, memory=4 << 30)
        assert run.code == 0 and run.out == truth[0], (name, run.err[-500:])
        assert StepIndex.load(store / STEP_CACHE, store_stamp(store)) is not None, "rebuilt and replaced"


@pytest.mark.slow
def test_links_planted_in_a_store_are_never_written_through(demo_store, tmp_path, truth):
    """Before: a read-only `rsk sparql --between` (or `rsk ask`) on this store overwrote victim.txt
    with its index, through rsk-time-index.bin.tmp (or rsk-step-index.json.tmp)."""
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    store = copy_of(demo_store, tmp_path)
    for name in (TIME_CACHE, STEP_CACHE):
        (store / name).unlink()
        (store / (name + ".tmp")).symlink_to(victim)
    assert answers(store) == truth
    assert victim.read_text() == "precious"
    # an index file that is itself a link is neither read (it may point anywhere) nor written through
    for name in (TIME_CACHE, STEP_CACHE):
        (store / name).unlink()
        (store / name).symlink_to(victim)
    assert answers(store) == truth
    assert victim.read_text() == "precious"
    assert not (store / TIME_CACHE).is_symlink() and not (store / STEP_CACHE).is_symlink()


# --- the ontology index in the user cache ---------------------------------------------------------

def ontology_cache_variants(good: dict) -> dict[str, bytes]:
    def edited(**index) -> bytes:
        return json.dumps({**good, "index": {**good["index"], **index}}).encode()

    first = next(iter(good["index"]["parents"]))
    return {
        "garbage": b"\x00\xff not json",
        "nested 200,000 deep": b"[" * 200_000 + b"]" * 200_000,
        "ranks of text": edited(rank={k: "x" for k in good["index"]["rank"]}),
        "labels cut short": edited(labels=[[x[0]] for x in good["index"]["labels"]]),
        "parents a number": edited(parents={k: 5 for k in good["index"]["parents"]}),
        "a parent that is not an IRI": edited(parents={first: ["urn:a> <urn:b"]}),
        "a key missing": json.dumps({**good, "index": {k: v for k, v in good["index"].items() if k != "edges"}}).encode(),
    }


@pytest.fixture(scope="module")
def ontology_cache(tmp_path_factory):
    """A cache folder holding the bundled ontology's index as `rsk parse` writes it, and its path."""
    from rsk.kb.resources import ontology_file

    folder = tmp_path_factory.mktemp("rsk-cache")
    run = run_rsk("parse", "wam grasp glass_cup", env={"RSK_CACHE_DIR": str(folder)}, cpu=60, memory=4 << 30)
    assert run.code == 0, run.err
    with ontology_file() as bundled:
        digest = hashlib.sha256(Path(bundled).read_bytes()).hexdigest()
    path = folder / "ontology" / f"{digest[:40]}.json"
    assert path.is_file()
    return folder, path, run.out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["garbage", "nested 200,000 deep", "ranks of text", "labels cut short",
                                  "parents a number", "a parent that is not an IRI", "a key missing"])
def test_a_forged_ontology_index_cache_is_rebuilt(ontology_cache, tmp_path, name):
    """Before: "nested", "ranks of text" and "labels cut short" were tracebacks of `rsk parse`."""
    folder, path, expected = ontology_cache
    good = json.loads(path.read_text())
    cache = tmp_path / "cache"
    shutil.copytree(folder, cache)
    forged = cache / "ontology" / path.name
    forged.write_bytes(ontology_cache_variants(good)[name])
    run = run_rsk("parse", "wam grasp glass_cup", env={"RSK_CACHE_DIR": str(cache)}, cpu=60, memory=4 << 30)
    assert run.code == 0 and run.out == expected, run.err[-600:]
    assert json.loads(forged.read_text()) == good, "the forged file is replaced by the rebuilt index"


@pytest.mark.java
@pytest.mark.slow
def test_a_forged_reasoner_report_is_not_believed(tmp_path):
    cache = tmp_path / "cache"
    env = {"RSK_CACHE_DIR": str(cache)}
    first = run_rsk("reason", env=env, cpu=120, memory=4 << 30, wall=600)
    assert first.code == 0, first.err
    [report] = (cache / "reason").glob("*.json")
    good = json.loads(report.read_text())
    for forged in ("[" * 100_000 + "]" * 100_000, "[1]", json.dumps({**good, "consistent": "no"}),
                   json.dumps({**good, "inferred": [["a"]]}), json.dumps({**good, "seconds": "soon"})):
        report.write_text(forged)
        run = run_rsk("reason", env=env, cpu=120, memory=4 << 30, wall=600)
        assert run.code == 0 and "consistent: yes (HermiT" in run.out, run.err[-600:]
        assert json.loads(report.read_text())["consistent"] is True


# --- the helpers --------------------------------------------------------------------------------

def test_is_iri_refuses_what_would_change_a_query():
    assert is_iri("urn:rsk:run:demo-wam/clip/3") and is_iri("https://w3id.org/rsk/onto#GlassCup")
    for text in (INJECTED, "no-scheme", "urn:a b", "urn:a\n", "urn:{x}", "", 5, None, "urn:a\\u003e"):
        assert not is_iri(text), text


def test_read_json_and_write_atomic_never_follow_a_link(tmp_path):
    target = tmp_path / "target.json"
    target.write_text('{"secret": 1}')
    link = tmp_path / "link.json"
    link.symlink_to(target)
    assert read_json(target) == {"secret": 1}
    assert read_json(link) is None
    assert read_json(tmp_path) is None and read_json(tmp_path / "none.json") is None
    (tmp_path / "big.json").write_text("[" + "0," * 1000 + "0]")
    assert read_json(tmp_path / "big.json", limit=100) is None
    write_atomic(link, b'{"new": 2}')
    assert target.read_text() == '{"secret": 1}' and not link.is_symlink() and read_json(link) == {"new": 2}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.json", "link.json", "target.json"]


def test_a_time_index_round_trips(tmp_path):
    index = TimeIndex([ClipSpan("urn:r/clip/0", 0.0, 1.0), ClipSpan("urn:r/clip/1", 0.5, 2.5)])
    index.save(tmp_path / "i.bin", "stamp")
    back = TimeIndex.load(tmp_path / "i.bin", "stamp")
    assert back.clips == index.clips and back.starts == index.starts and back.longest == 2.0
    assert TimeIndex.load(tmp_path / "i.bin", "another stamp") is None


# --- the clip log in a store folder ---------------------------------------------------------------

@pytest.mark.slow
def test_links_in_a_stores_clip_log_are_refused(demo_store, tmp_path):
    """Before: a read-only `rsk sparql` on a store from someone else appended set-aside records to the
    target of a planted rsk-set-aside-*.trig link, and a rsk-pending-*.trig link to a private file was
    read, its first line printed and its bytes copied into the store folder (or loaded into the store)."""
    private = tmp_path / "private.txt"
    private.write_text("precious\n")
    store = copy_of(demo_store, tmp_path / "a")
    (store / "rsk-pending-000000.trig").write_text("<urn:a> <urn:b> <urn:c> .\n# rsk-end\nnot {{ trig\n# rsk-end\n")
    (store / "rsk-set-aside-000000.trig").symlink_to(private)
    run = run_rsk("sparql", store, "ASK { ?s ?p ?o }", cpu=60, memory=4 << 30)
    assert run.code == 3 and run.one_line and "is a link" in run.err, run.err[-500:]
    assert private.read_text() == "precious\n"

    store = copy_of(demo_store, tmp_path / "b")
    (store / "rsk-pending-000000.trig").symlink_to(private)
    run = run_rsk("sparql", store, "ASK { ?s ?p ?o }", cpu=60, memory=4 << 30)
    assert run.code == 3 and run.one_line and "not a regular file" in run.err, run.err[-500:]
    assert "precious" not in run.err and not list(store.glob("rsk-set-aside-*"))
    (store / "rsk-pending-000000.trig").unlink()  # as the message says: the store opens again
    run = run_rsk("sparql", store, "ASK { ?s ?p ?o }", cpu=60, memory=4 << 30)
    assert run.code == 0 and run.out.strip() == "true", run.err
