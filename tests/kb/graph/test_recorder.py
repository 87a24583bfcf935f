"""Recording clip observations: each clip on its frames' own times, consumers in order, the
JSON-lines and N-Quads outputs clip by clip, usage errors before anything is opened, Ctrl-C."""
from __future__ import annotations

import io
import json
from datetime import datetime, timezone

import pytest
from rdflib import Dataset, Namespace, URIRef

from rsk.clip import ClipObservation, ClipStream, WordSense
from rsk.errors import UsageError
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.recorder import JsonLines, StreamCheck, record, record_run

RS = Namespace("https://w3id.org/rsk/onto#")
B = "urn:rsk:run:rec/"
# A camera that stalls: frames 0-39 at 30 fps, then 2 s of nothing, then on at 30 fps.
STAMP = [i / 30 + (2.0 if i > 39 else 0.0) for i in range(75)]
CAPTIONS = ["wam grasp glass_cup", "wam hold glass_cup", "wam release glass_cup", "wam grasp glass_cup"]


def observation(k: int, text: str | None = None) -> ClipObservation:
    first, last = 15 * k, 15 * k + 29
    words = tuple((text or CAPTIONS[k % len(CAPTIONS)]).split())
    return ClipObservation(index=k, start_frame=first, end_frame=last, start=STAMP[first], end=STAMP[last],
                           fps=30.0, tokens=words, probs=(0.9,) * len(words),
                           wallclock_start=datetime(2026, 12, 14, 9, 0, tzinfo=timezone.utc) if k == 0 else None)


class Clips:
    """A ClipStream over ready-made observations (as a camera's captioner would yield them)."""

    source, fps, model, dropped = "urn:rsk:video:test", 30.0, "urn:rsk:model:0123456789ab", 0

    def __init__(self, clips, interrupt_after: int | None = None):
        self.clips, self.interrupt_after, self.frames, self.closed = list(clips), interrupt_after, 0, False

    def __iter__(self):
        for clip in self.clips:
            if self.interrupt_after is not None and clip.index == self.interrupt_after:
                raise KeyboardInterrupt
            self.frames = clip.end_frame + 1
            yield clip

    def close(self) -> None:
        self.closed = True


def test_a_clip_record_checks_itself():
    clip = observation(1)
    assert clip.text == "wam hold glass_cup" and clip.confidence == pytest.approx(0.9)
    with pytest.raises(ValueError, match="3 words but 2 probabilities"):
        ClipObservation(0, 0, 29, 0.0, 1.0, 30.0, ("a", "b", "c"), (0.5, 0.5))
    with pytest.raises(ValueError, match="word senses"):
        ClipObservation(0, 0, 29, 0.0, 1.0, 30.0, ("a",), (0.5,), words=())
    sensed = ClipObservation(0, 0, 29, 0.0, 1.0, 30.0, ("cup",), (0.5,), words=(WordSense("cup", str(RS.Cup), 0.7),))
    assert sensed.words[0].term == str(RS.Cup)
    assert isinstance(Clips([]), ClipStream)


def test_every_clip_is_stored_on_its_frames_own_times():
    dg = DynamicGraph(None, base=B)
    records = list(record([observation(k) for k in range(4)], dg))
    assert [(r.write.start, r.write.end) for r in records] == [(STAMP[15 * k], STAMP[15 * k + 29]) for k in range(4)]
    rows = dg.store.query(f"SELECT ?c ?s ?e WHERE {{ ?c <{RS.startSeconds}> ?s ; <{RS.endSeconds}> ?e }}").values()
    assert sorted(rows) == sorted((f"{B}clip/{k}", STAMP[15 * k], STAMP[15 * k + 29]) for k in range(4))
    assert dg.store.index.at(2.3) == [f"{B}clip/1", f"{B}clip/2"]  # inside the stall: from the stamps


def test_consumers_run_in_order_and_see_what_was_written():
    seen = []
    check = StreamCheck()
    sink = io.StringIO()
    consumers = [check, lambda rec: seen.append((rec.write.index, len(rec.violations))), JsonLines(sink, B)]
    dg = DynamicGraph(None, base=B)
    bad = observation(2, "wam release glass_cup")  # released before any grasp: a rule violation
    list(record([bad], dg, consumers))
    assert seen == [(0, 1)] and check.violations == 1  # the check ran before the next consumer
    (line,) = sink.getvalue().splitlines()
    rec = json.loads(line)
    assert rec["index"] == 0 and rec["start"] == STAMP[30] and rec["violations"] and rec["caption"] == bad.text


def test_a_run_to_a_file_and_its_report(tmp_path):
    out = tmp_path / "run.trig"
    clips = Clips(observation(k) for k in range(4))
    report = record_run(clips, out=out, base=B)
    assert clips.closed and report.clips == 4 and report.frames == 75 and not report.interrupted
    assert "captioned 4 clips (75 frames)" in report.summary() and str(out) in report.summary()
    ds = Dataset()
    ds.parse(out, format="trig")
    assert ds.default_graph.value(URIRef(B + "clip/3"), RS.startSeconds).toPython() == pytest.approx(STAMP[45])
    assert (URIRef(B + "run"), URIRef("http://www.w3.org/ns/prov#wasAssociatedWith"),
            URIRef(Clips.model)) in ds.default_graph


def test_nquads_and_jsonl_are_written_clip_by_clip(tmp_path):
    sink = io.StringIO()
    record_run(Clips(observation(k) for k in range(2)), emit="nquads", sink=sink, base=B)
    g = Dataset()
    g.parse(data=sink.getvalue(), format="nquads")
    assert {str(c) for c in g.default_graph.subjects(RS.clipIndex, None)} == {B + "clip/0", B + "clip/1"}
    sink = io.StringIO()
    record_run(Clips(observation(k) for k in range(3)), emit="jsonl", sink=sink, base=B)
    assert [json.loads(line)["index"] for line in sink.getvalue().splitlines()] == [0, 1, 2]


def test_usage_errors_come_before_the_stream_is_opened(tmp_path):
    opened = []

    def camera():
        opened.append(1)
        return Clips([])

    for kwargs, message in ((dict(out=tmp_path / "x.ttl", store=str(tmp_path / "s")), "exclude each other"),
                            (dict(out=tmp_path / "x.txt"), "cannot tell the format"),
                            (dict(store=str(tmp_path / "s"), emit="ttl"), "only --emit jsonl"),
                            (dict(emit="yaml", sink=io.StringIO()), "--emit yaml")):
        with pytest.raises(UsageError, match=message):
            record_run(camera, **kwargs)
    assert opened == [] and not (tmp_path / "s").exists()


def test_ctrl_c_keeps_every_clip_so_far(tmp_path):
    out = tmp_path / "run.nq"
    (tmp_path / "run.nq").write_text("an earlier output\n")
    report = record_run(Clips((observation(k) for k in range(4)), interrupt_after=2), out=out, base=B)
    assert report.interrupted and report.clips == 2
    g = Dataset()
    g.parse(out, format="nquads")  # the file streamed so far, in place of the earlier output
    assert {str(c) for c in g.default_graph.subjects(RS.clipIndex, None)} == {B + "clip/0", B + "clip/1"}
    assert list(tmp_path.glob(".*partial")) == []


def test_a_run_into_a_store_writes_one_transaction_per_clip(tmp_path):
    from rsk.kb.graph.store import Durability, open_store

    report = record_run(Clips(observation(k) for k in range(3)), store=str(tmp_path / "s"), base=B)
    assert report.clips == 3 and report.out == str(tmp_path / "s")
    assert list(tmp_path.joinpath("s").glob("rsk-pending-*")) == []  # no clip log: each clip committed
    store = open_store(tmp_path / "s", read_only=True)
    assert store.durability is Durability.transaction and len(store.index) == 3
    store.close()
