"""The embedded store's clip log: durable appends loaded into RocksDB in the background, read-your-
writes, recovery of a killed writer's log (torn tail, replay of a body already loaded, a segment
that does not parse), and the timer that loads a live writer's clips."""
from __future__ import annotations

import time

import pyoxigraph as ox
import pytest
from rdflib import BNode, Namespace, URIRef

from rsk.errors import StoreError
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.backends.embedded import EmbeddedStore
from rsk.kb.graph.cliplog import END_MARK, LOG_PREFIX, LOG_SUFFIX, ClipLog, pending_segments
from rsk.kb.graph.store import Durability
from rsk.kb.graph.timeindex import ClipSpan

RS = Namespace("https://w3id.org/rsk/onto#")
B = "urn:rsk:run:log/"
CAPS = ["wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl", "wam release glass_cup"]
SPAN = ClipSpan("urn:x:clip/0", 0.0, 1.0)
CLIP_COUNT = f"SELECT (COUNT(?c) AS ?n) WHERE {{ ?c a <{RS.Clip}> }}"


def clip_count(store) -> int:
    return int(store.query(CLIP_COUNT).rows[0][0].value)


def write_clips(dg: DynamicGraph, n: int, start: int = 0) -> None:
    for k in range(start, start + n):
        dg.add_clip(CAPS[k % 3], 15 * k, 15 * k + 29, 30.0, confidence=0.9)


class Recording(EmbeddedStore):
    """The real store, keeping a copy of every appended body (to build log files by hand)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.bodies: list[str] = []

    def append_clip(self, body: str, span) -> None:
        self.bodies.append(body)
        super().append_clip(body, span)


def segment(directory, number: int, data: bytes):
    path = directory / f"{LOG_PREFIX}{number:08d}{LOG_SUFFIX}"
    path.write_bytes(data)
    return path


def marked(bodies) -> bytes:
    return b"".join(b.encode() + END_MARK for b in bodies)


def test_appended_clips_are_read_back_at_once_and_the_log_empties(tmp_path):
    store = EmbeddedStore(tmp_path / "s")
    assert store.log is not None
    dg = DynamicGraph(store, base=B)
    write_clips(dg, 50)
    assert clip_count(store) == 50  # the query loads the log first
    assert pending_segments(tmp_path / "s") == []
    write_clips(dg, 7, start=50)
    assert len(dg.events()) == 57
    dg.close()
    assert pending_segments(tmp_path / "s") == []
    again = EmbeddedStore(tmp_path / "s", read_only=True)
    assert clip_count(again) == 57


def test_log_and_transactions_store_the_same_quads(tmp_path):
    quads = []
    for log in (True, False):
        store = EmbeddedStore(tmp_path / f"s{log}", durability=Durability.clip_log if log else Durability.transaction)
        assert (store.log is not None) == log
        dg = DynamicGraph(store, base=B, started=__import__("datetime").datetime(2026, 1, 1))
        write_clips(dg, 12)
        quads.append({q for q in store.quads() if q[3] != URIRef(B + "ontology")})
        assert store.query(f"ASK {{ GRAPH <{B}ontology> {{ ?s ?p ?o }} }}").boolean  # G_e written once either way
        store.close()
    assert quads[0] == quads[1]
    assert not any(isinstance(t, BNode) for q in quads[0] for t in (q[0], q[2]))


def test_recovery_drops_a_torn_tail_and_keeps_every_complete_body(tmp_path):
    src = Recording(tmp_path / "src", durability=Durability.transaction)
    dg = DynamicGraph(src, base=B)
    write_clips(dg, 3)
    torn = src.bodies[2].encode()[: len(src.bodies[2]) // 2]  # killed in the middle of clip 2
    EmbeddedStore(tmp_path / "s").close()
    segment(tmp_path / "s", 0, marked(src.bodies[:2]) + torn)
    store = EmbeddedStore(tmp_path / "s")
    assert store.recovery.bodies == 2 and store.recovery.torn_bytes == len(torn)
    assert pending_segments(tmp_path / "s") == []
    ks = sorted(r[0] for r in store.query(f"SELECT ?k WHERE {{ ?c <{RS.clipIndex}> ?k }}").values())
    assert ks == [0, 1]
    dg2 = DynamicGraph(store, base=B)  # goes on after the last clip recovered
    assert str(dg2.add_clip("none", 45, 74, 30.0)).endswith("/clip/2")


def test_replaying_a_body_already_loaded_changes_nothing(tmp_path):
    """A writer killed after loading a segment but before deleting it: the replay is a no-op."""
    store = Recording(tmp_path / "s")
    dg = DynamicGraph(store, base=B)
    write_clips(dg, 20)
    before = set(store.quads())
    store.close()
    segment(tmp_path / "s", 3, marked(store.bodies))
    again = EmbeddedStore(tmp_path / "s")
    assert again.recovery.bodies == 20
    assert set(again.quads()) == before


def test_a_segment_that_does_not_parse_is_kept_aside_and_the_store_opens(tmp_path):
    EmbeddedStore(tmp_path / "s").close()
    segment(tmp_path / "s", 0, b"<urn:a> <urn:b> \"unterminated .\n" + END_MARK)
    store = EmbeddedStore(tmp_path / "s")
    assert len(store.recovery.rejected) == 1 and ".rejected" in store.recovery.rejected[0]
    assert pending_segments(tmp_path / "s") == []
    assert list((tmp_path / "s").glob("*.rejected"))  # nothing is deleted
    assert len(store) == 0


def test_a_failed_background_load_is_reported_and_its_segment_kept(tmp_path):
    store = EmbeddedStore(tmp_path / "s")
    store.append_clip('<urn:a> <urn:b> "unterminated .\n', SPAN)
    with pytest.raises(StoreError, match="loading the clip log failed.*load when the store is next opened"):
        store.sync()
    with pytest.raises(StoreError, match="loading the clip log failed"):
        store.append_clip("<urn:a> <urn:b> <urn:c> .\n", SPAN)
    with pytest.raises(StoreError):
        store.close()
    assert len(pending_segments(tmp_path / "s")) == 1  # kept
    again = EmbeddedStore(tmp_path / "s")
    assert again.recovery.rejected and len(again) == 0


def test_a_read_only_open_recovers_a_killed_writers_log(tmp_path):
    src = Recording(tmp_path / "src", durability=Durability.transaction)
    write_clips(DynamicGraph(src, base=B), 4)
    EmbeddedStore(tmp_path / "s").close()
    segment(tmp_path / "s", 0, marked(src.bodies))
    reader = EmbeddedStore(tmp_path / "s", read_only=True)
    assert reader.recovery.bodies == 4 and clip_count(reader) == 4
    assert pending_segments(tmp_path / "s") == []


def test_the_timer_loads_a_live_writers_clips_without_a_query(tmp_path):
    """A camera's clips reach RocksDB within about `delay` s although nothing asks for them, so
    `rsk serve` on the store, or the next open, finds them there."""
    store = EmbeddedStore(tmp_path / "s")
    assert store.log.delay <= 0.5
    dg = DynamicGraph(store, base=B)
    write_clips(dg, 3)
    clip_index = ox.NamedNode(str(RS.clipIndex))
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and pending_segments(tmp_path / "s"):
        time.sleep(0.05)
    assert pending_segments(tmp_path / "s") == []
    assert len(list(store._ox.quads_for_pattern(None, clip_index, None))) == 3  # in RocksDB, no sync
    dg.close()


def test_big_batches_are_split_and_all_land(tmp_path):
    store = EmbeddedStore(tmp_path / "s")
    store.log.close()
    store.log = ClipLog(store._ox, tmp_path / "s", batch=25, delay=10.0)  # only size rotates here
    dg = DynamicGraph(store, base=B)
    write_clips(dg, 260)
    assert clip_count(store) == 260
    ks = sorted(r[0] for r in store.query(f"SELECT ?k WHERE {{ ?c <{RS.clipIndex}> ?k }}").values())
    assert ks == list(range(260))
    store.close()


class Counting:
    """pyoxigraph's store, counting the bulk loads it is given (and failing one when asked)."""

    def __init__(self, inner: ox.Store, fail_on: int | None = None):
        self.inner, self.fail_on, self.loads = inner, fail_on, []

    def bulk_load(self, data, fmt, lenient=False):
        self.loads.append(data.count(END_MARK))
        if len(self.loads) == self.fail_on:
            raise OSError("disk full")
        self.inner.bulk_load(data, fmt, lenient=lenient)


def test_a_lone_segment_is_loaded_in_pieces_by_both_loaders(tmp_path):
    store = EmbeddedStore(tmp_path / "s")
    store.log.close()
    counting = Counting(store._ox)
    store.log = ClipLog(counting, tmp_path / "s", batch=10_000, delay=60.0, min_piece=40)
    dg = DynamicGraph(store, base=B)
    write_clips(dg, 101)
    assert clip_count(store) == 101  # sync: the one segment, split in two
    assert sorted(counting.loads) == [50, 51] and pending_segments(tmp_path / "s") == []
    write_clips(dg, 30, start=101)  # under two pieces' worth: one load
    assert clip_count(store) == 131 and counting.loads[2:] == [30]
    store.close()


def test_a_failed_piece_keeps_the_whole_segment_for_the_next_open(tmp_path):
    store = EmbeddedStore(tmp_path / "s")
    store.log.close()
    store.log = ClipLog(Counting(store._ox, fail_on=2), tmp_path / "s", batch=10_000, delay=60.0, min_piece=40)
    dg = DynamicGraph(store, base=B)
    write_clips(dg, 100)
    with pytest.raises(StoreError, match="kept"):
        store.sync()
    assert len(pending_segments(tmp_path / "s")) == 1  # one piece loaded, the file stays
    with pytest.raises(StoreError):
        store.close()
    again = EmbeddedStore(tmp_path / "s")
    assert again.recovery.bodies == 100 and clip_count(again) == 100
    again.close()
