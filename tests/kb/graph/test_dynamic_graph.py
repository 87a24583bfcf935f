"""The dynamic graph: the contract's data model per clip, time questions, runs, crash safety."""
from __future__ import annotations

import random
import signal
import subprocess
import sys
import textwrap
import time
from datetime import datetime, timezone

import pytest
from rdflib import RDF, RDFS, Graph, Literal, Namespace, URIRef
from rdflib.compare import isomorphic

from rsk.errors import ParseError, UsageError
from rsk.kb.graph.dynamic_graph import DynamicGraph, model_iri, new_base
from rsk.kb.graph.store import open_store
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex, bind_graphs

RS = Namespace("https://w3id.org/rsk/onto#")
TIME = Namespace("http://www.w3.org/2006/time#")
PROV = Namespace("http://www.w3.org/ns/prov#")
B = "urn:rsk:run:test/"
POUR = "wam pour cold_water from glass_cup to centric_bowl"
STREAM = ["none", "wam grasp glass_cup", "wam grasp glass_cup", POUR, POUR, "wam release glass_cup", "none"]


def write(captions, base=B, store=None, **kw) -> DynamicGraph:
    dg = DynamicGraph(store, base=base, **kw)
    for k, text in enumerate(captions):
        dg.add_clip(text, 15 * k, 15 * k + 29, 30.0, confidence=0.9)
    return dg


@pytest.fixture(scope="module")
def dg() -> DynamicGraph:
    return write(STREAM)


def test_clip_graph_is_the_contract_model(dg):
    got = dg.graph_between(1.6, 1.6).graph(URIRef(B + "clip/3"))
    e, ent = URIRef(B + "clip/3/event"), lambda t: URIRef(B + "entity/" + t)
    want = Graph()
    for t in [
        (e, RDF.type, RS.Pouring), (e, RS.hasAgent, ent("wam")), (e, RS.hasPatient, ent("cold_water")),
        (e, RS.hasSource, ent("glass_cup")), (e, RS.hasDestination, ent("centric_bowl")),
        (e, RS.observedIn, URIRef(B + "clip/3")),
        (ent("wam"), RS.pours, ent("cold_water")),
        (ent("cold_water"), RS.pouredFrom, ent("glass_cup")), (ent("cold_water"), RS.pouredInto, ent("centric_bowl")),
        (ent("wam"), RDF.type, RS.WAMArm), (ent("cold_water"), RDF.type, RS.ColdWater),
        (ent("glass_cup"), RDF.type, RS.GlassCup), (ent("centric_bowl"), RDF.type, RS.CentricBowl),
    ]:
        want.add(t)
    for tok in ("wam", "cold_water", "glass_cup", "centric_bowl"):
        want.add((ent(tok), RDFS.label, Literal(tok)))
    assert isomorphic(Graph() + got, want)


def test_graph_between_with_ontology(dg):
    ds = dg.graph_between(0, 0.1, ontology=True)
    assert len(ds.graph(URIRef(B + "ontology"))) > 0
    assert {g.identifier for g in ds.graphs() if len(g)} >= {URIRef(B + "clip/0"), URIRef(B + "ontology")}


def test_clip_metadata(dg):
    ds = dg.graph_between(1.6, 1.6)
    c = URIRef(B + "clip/3")
    meta = ds.default_graph
    assert (c, RDF.type, RS.Clip) in meta
    assert meta.value(c, RS.clipIndex).toPython() == 3
    assert meta.value(c, RS.startFrame).toPython() == 45 and meta.value(c, RS.endFrame).toPython() == 74
    assert meta.value(c, RS.startSeconds).toPython() == 1.5
    assert meta.value(c, RS.endSeconds).toPython() == pytest.approx(74 / 30)
    assert str(meta.value(c, RS.captionText)) == POUR
    assert meta.value(c, RS.confidence).toPython() == 0.9
    assert meta.value(c, PROV.wasGeneratedBy) == URIRef(B + "run")
    assert meta.value(c, RS.inRun) == URIRef(B + "run")
    assert meta.value(c, RS.fps) is None  # a clip's frame rate is its run's
    begin = meta.value(c, TIME.hasBeginning)
    assert begin == URIRef(B + "clip/3/begin")
    pos = meta.value(begin, TIME.inTimePosition)
    assert meta.value(pos, TIME.numericPosition).toPython() == 1.5
    clock = URIRef(B + "clock")
    assert meta.value(pos, TIME.hasTRS) == clock
    # entailed by the ranges of time:hasBeginning and time:inTimePosition, so not stored
    assert (begin, RDF.type, TIME.Instant) not in meta and (pos, RDF.type, TIME.TimePosition) not in meta
    run_facts = dg.store.query(f"""SELECT ?fps WHERE {{ <{B}run> <{RS.fps}> ?fps .
        <{clock}> a <{TIME.TRS}> ; <{RDFS.comment}> ?why }}""").rows
    assert [float(r[0]) for r in run_facts] == [30.0]


def test_a_clip_at_another_frame_rate_says_so():
    dg = DynamicGraph(None, base=B)
    dg.add_clip(POUR, 0, 29, 30.0)
    dg.add_clip(POUR, 15, 44, 25.0)
    fps = {str(r[0]): float(r[1]) for r in dg.store.query(
        f"SELECT ?c ?f WHERE {{ ?c <{RS.fps}> ?f }}").rows}
    assert fps == {B + "run": 30.0, B + "clip/1": 25.0}


def test_entities_are_stable_across_clips(dg):
    rows = dg.store.query(
        f"SELECT DISTINCT ?x WHERE {{ GRAPH ?g {{ ?x a <{RS.GlassCup}> }} }}").rows
    assert [str(r[0]) for r in rows] == [B + "entity/glass_cup"]


def test_ontology_graph_written_once(dg):
    n = dg.store.query(f"SELECT (COUNT(*) AS ?n) WHERE {{ GRAPH <{B}ontology> {{ ?s ?p ?o }} }}").rows[0][0]
    assert int(n) > 0
    subclass = dg.store.query(
        f"ASK {{ GRAPH <{B}ontology> {{ <{RS.GlassCup}> ?p ?o }} }}")
    assert subclass.boolean
    dg2 = write([POUR], base="urn:rsk:run:twice/")
    count = "SELECT (COUNT(*) AS ?n) WHERE { GRAPH <urn:rsk:run:twice/ontology> { ?s ?p ?o } }"
    once = dg2.store.query(count).values()[0][0]
    dg2.add_clip(POUR, 60, 89, 30.0, confidence=0.9)
    dg2.add_clip("wam pour cold_water from glass_cup to centric_bowl", 75, 104, 30.0)
    assert once > 0 and dg2.store.query(count).values()[0][0] == once  # no G_e written again


def test_none_is_noaction_without_agent(dg):
    ev = [e for e in dg.events() if e.clip == B + "clip/0"][0]
    assert ev.types == [str(RS.NoAction)] and ev.roles == {}


def test_events_in_time_order(dg):
    evs = dg.events()
    assert [e.index for e in evs] == list(range(len(STREAM)))
    assert evs[3].roles == {"hasAgent": B + "entity/wam", "hasPatient": B + "entity/cold_water",
                            "hasSource": B + "entity/glass_cup", "hasDestination": B + "entity/centric_bowl"}
    assert [e.index for e in dg.events(1.0, 1.2)] == [1, 2]


def test_holds_at_and_during(dg):
    grasps = str(RS.grasps)
    # clips 1 and 2 (0.5..1.4667, 1.0..1.9667) say the WAM grasps the cup
    assert [f.object for f in dg.holds_at(1.2, grasps)] == [B + "entity/glass_cup"]
    fact = dg.holds_at(1.2, grasps)[0]
    assert (fact.start, fact.end) == (0.5, pytest.approx(59 / 30))
    assert dg.holds_during(0.6, 1.9, grasps)
    # out of scope: the window reaches past the last grasping clip, so it does not hold during it
    assert dg.holds_during(0.6, 2.5, grasps) == []
    assert dg.holds_during(0.1, 1.0, grasps) == []
    assert dg.holds_at(3.0, grasps) == []


def test_unparsed_caption_is_kept_as_metadata():
    dg = DynamicGraph(None, base="urn:rsk:run:bad/")
    c = dg.add_clip("pour pour the wam", 0, 29, 30.0)
    rows = dg.store.query(f"SELECT ?t ?why WHERE {{ <{c}> <{RS.captionText}> ?t ; <{RDFS.comment}> ?why }}").rows
    assert str(rows[0][0]) == "pour pour the wam" and "did not parse" in str(rows[0][1])
    with pytest.raises(ParseError):
        dg.add_clip("pour pour the wam", 15, 44, 30.0, strict=True)
    assert dg.clips_written == 1


def test_bad_arguments():
    dg = DynamicGraph(None)
    with pytest.raises(UsageError):
        dg.add_clip("none", 10, 5, 30.0)
    with pytest.raises(UsageError):
        dg.add_clip("none", 0, 5, 0)
    with pytest.raises(UsageError):
        dg.add_clip("none", 0, 5, 30.0, confidence=1.5)
    with pytest.raises(UsageError):
        DynamicGraph(None, base="no scheme")


def test_runs_merge_without_collision():
    store = open_store(None)
    a = write(STREAM, base=new_base(), store=store)
    b = write(STREAM[:3], base=new_base(), store=store)
    assert a.base != b.base
    runs = store.query(f"SELECT ?r (COUNT(?c) AS ?n) WHERE {{ ?c <{RS.inRun}> ?r }} GROUP BY ?r").values()
    assert sorted(n for _, n in runs) == [3, len(STREAM)]
    # one shared index answers for both runs: clip 1 of each is at t = 0.6
    assert len(DynamicGraph(store).holds_at(0.6, str(RS.grasps))) == 2


def test_reusing_a_base_goes_on_numbering():
    store = open_store(None)
    write(STREAM[:2], store=store)
    dg = DynamicGraph(store, base=B)
    assert dg.add_clip("none", 300, 329, 30.0) == URIRef(B + "clip/2")


def test_on_clip_hook_sees_each_clip():
    seen = []
    dg = DynamicGraph(None, base=B, model=model_iri(b"weights"))
    dg.on_clip.append(lambda w: seen.append((w.index, len(w.graph), w.metadata.value(w.iri, RS.clipIndex))))
    dg.add_clip(POUR, 0, 29, 30.0, token_probs=[0.9] * 7)
    dg.add_clip("none", 15, 44, 30.0)
    assert [s[0] for s in seen] == [0, 1] and seen[0][1] == 17 and seen[1][2].toPython() == 1
    model = dg.store.query(f"SELECT ?m WHERE {{ <{B}clip/0> <{PROV.wasAttributedTo}> ?m }}").values()
    assert model[0][0].startswith("urn:rsk:model:") and len(model[0][0]) == len("urn:rsk:model:") + 12


def test_wallclock_is_an_xsd_datetimestamp():
    dg = DynamicGraph(None, base=B)
    when = datetime(2026, 12, 14, 9, 0, 0, tzinfo=timezone.utc)
    dg.add_clip("none", 0, 29, 30.0, wallclock_start=when)
    rows = dg.store.query(f"SELECT ?w WHERE {{ <{B}clip/0/begin> <{TIME.inXSDDateTimeStamp}> ?w }}").rows
    assert str(rows[0][0]).startswith("2026-12-14T09:00:00")
    # written as xsd:dateTimeStamp; Oxigraph stores that value space as xsd:dateTime
    assert str(rows[0][0].datatype).endswith(("#dateTimeStamp", "#dateTime"))


# --- the time index ---------------------------------------------------------------------------


def test_time_index_matches_a_scan():
    rng = random.Random(7)
    spans = []
    t = 0.0
    for k in range(500):
        t += rng.choice([0.0, 0.5, 1.0])
        spans.append(ClipSpan(f"urn:c/{k}", t, t + rng.choice([0.0, 0.5, 1.0, 3.0])))
    index = TimeIndex(spans[::-1])
    for _ in range(200):
        a = rng.uniform(-1, t + 2)
        b = a + rng.choice([0.0, 0.3, 2.0, 10.0])
        want = sorted(s.clip for s in spans if s.start <= b and s.end >= a)
        assert sorted(index.between(a, b)) == want
    with pytest.raises(UsageError):
        index.between(5, 4)


@pytest.mark.parametrize("query,head", [
    ("SELECT ?x WHERE { GRAPH ?g { ?x ?p ?o } }", "SELECT ?x WHERE { VALUES ?g"),
    ("PREFIX a: <urn:a#x> SELECT * { GRAPH ?g { ?x ?p '{' } }", "SELECT * { VALUES ?g"),
    ("CONSTRUCT { ?x ?p ?o } WHERE { GRAPH ?g { ?x ?p ?o } }", "WHERE { VALUES ?g"),
    ("ASK { GRAPH ?g { ?x ?p ?o } } # where {", "ASK { VALUES ?g"),
    ("SELECT ?x WHERE { { SELECT ?x WHERE { ?x ?p ?g } } }", "SELECT ?x WHERE { VALUES ?g"),
])
def test_bind_graphs_injects_values(query, head):
    out = bind_graphs(query, ["urn:g/1", "urn:g/2"])
    assert head in out and "<urn:g/1> <urn:g/2>" in out
    import pyoxigraph as ox

    ox.Store().query(out)  # still valid SPARQL


def test_bind_graphs_needs_g():
    with pytest.raises(UsageError, match=r"\?g"):
        bind_graphs("SELECT ?x WHERE { ?x ?p ?o }", ["urn:g"])


# --- crash safety -----------------------------------------------------------------------------

WRITER = textwrap.dedent("""
    import sys
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    dg = DynamicGraph(sys.argv[1], base="urn:rsk:run:killed/")
    caps = ["wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl", "wam release glass_cup"]
    k = 0
    while True:
        dg.add_clip(caps[k % 3], 15 * k, 15 * k + 29, 30.0, confidence=0.9, token_probs=[0.9] * 7)
        print(k, flush=True)
        k += 1
""")


@pytest.mark.slow
@pytest.mark.parametrize("after", [150, 4000], ids=["in-the-first-segment", "with-loads-in-flight"])
def test_sigkill_keeps_every_finished_clip(tmp_path, after):
    """Killed while appending clip k (early: only the clip log holds the clips; later: segments
    are being bulk-loaded in the background): reopening finds clips 0..k-1, each whole."""
    path = tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    reported = -1
    deadline = time.monotonic() + 60
    while reported < after and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        reported = int(line)
    time.sleep(random.uniform(0.0, 0.05))  # land inside a later write
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert reported >= after, "the writer did not get going"
    store = open_store(path)
    ks = sorted(r[0] for r in store.query(f"SELECT ?k WHERE {{ ?c <{RS.clipIndex}> ?k }}").values())
    assert ks == list(range(len(ks))) and len(ks) > reported  # contiguous, nothing reported is lost
    complete = store.query(f"""SELECT (COUNT(?c) AS ?n) WHERE {{ ?c <{RS.clipIndex}> ?k ;
        <{RS.tokenProbabilities}> ?tp ; <{TIME.hasEnd}> ?end . ?end <{TIME.inTimePosition}> ?p .
        ?p <{TIME.hasTRS}> ?u . GRAPH ?c {{ ?e <{RS.observedIn}> ?c ; a ?t }} }}""").values()[0][0]
    assert complete == len(ks)  # no clip is half written
    dg = DynamicGraph(store, base="urn:rsk:run:killed/")
    assert dg.add_clip("none", 0, 29, 30.0) == URIRef(f"urn:rsk:run:killed/clip/{len(ks)}")
