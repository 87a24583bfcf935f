"""Recording a caption run: clip observations into a dynamic graph, a store or a file, as they come.

    run = record_run(lambda: caption_source("examples/pour.mp4"), out=Path("pour.trig"))
    for rec in record(clips, DynamicGraph(store), [StreamCheck(), JsonLines(sys.stdout, base)]): ...

`record` is the loop: each `rsk.clip.ClipObservation` is written by `DynamicGraph.add_observation`
the moment it comes, then handed, with what was written, to each consumer in turn (the streaming
SHACL check, the JSON-lines record, anything else); it yields one `ClipRecord` per clip.
`record_run` is the whole of `rsk caption` around it: outputs checked before anything is opened,
the store opened with one transaction per clip, N-Quads and JSON lines written clip by clip, the
other formats once, atomically, at the end (or on Ctrl-C), and a `RunReport` of what was done.
"""
from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable, Iterable, Iterator, Sequence

from rsk.clip import ClipObservation, ClipStream
from rsk.errors import RskNote, UsageError
from rsk.kb.graph.dynamic_graph import ClipWrite, DynamicGraph
from rsk.kb.graph.store import EMIT_FORMATS, Durability, open_store
from rsk.outputs import check_writable

# What `rsk caption` writes: rdflib format names, plus jsonl (one JSON object per clip).
RUN_FORMATS = (*EMIT_FORMATS, "jsonl")
SUFFIX_FORMAT = {
    ".ttl": "ttl", ".trig": "trig", ".nq": "nquads", ".nquads": "nquads", ".nt": "nt",
    ".jsonld": "json-ld", ".json": "json-ld", ".jsonl": "jsonl",
}
STREAMED = ("nquads", "jsonl")  # written clip by clip; the rest once at the end


@dataclass
class ClipRecord:
    """What recording one clip did: the observation, what was written, and what consumers found."""

    observation: ClipObservation
    write: ClipWrite
    violations: list = field(default_factory=list)  # the streaming check's results (rsk.kb.rules.shacl.Result)
    expected: dict | None = None  # the next step expected after this clip (rsk.kb.episodes.expectation)


Consumer = Callable[[ClipRecord], Any]


def record(clips: Iterable[ClipObservation], graph: DynamicGraph,
           consumers: Sequence[Consumer] = ()) -> Iterator[ClipRecord]:
    """Write each clip into `graph` as it comes, hand it to every consumer, yield its record."""
    for clip in clips:
        rec = ClipRecord(clip, graph.add_observation(clip))
        for consume in consumers:
            consume(rec)
        yield rec


class StreamCheck:
    """The streaming SHACL check as a consumer: each clip's results go on `record.violations` and,
    one by one, to `on_result` (e.g. printing them); `violations` counts those of severity Violation."""

    def __init__(self, validator: Any = None, on_result: Callable[[Any], Any] | None = None):
        from rsk.kb.rules.shacl import StreamValidator

        self.validator = validator if validator is not None else StreamValidator()
        self.on_result = on_result
        self.violations = 0

    def __call__(self, rec: ClipRecord) -> None:
        rec.violations = list(self.validator.check_write(rec.write))
        self.violations += sum(r.severity == "Violation" for r in rec.violations)
        if self.on_result is not None:
            for result in rec.violations:
                self.on_result(result)


def clip_json(rec: ClipRecord, base: str) -> dict:
    """The JSON-lines record of one stored clip (schema in docs/robots.md): times, caption,
    confidence, the event with its roles and every entity's IRI and class."""
    from rsk.kb.ontology.command import entity_iri
    from rsk.kb.rdf import local_name

    write, clip = rec.write, rec.observation
    cmd = write.command
    roles: dict[str, str] = {}
    entities: dict[str, dict[str, str | None]] = {}
    if cmd is not None:
        for role, link in cmd.roles.items():
            roles[local_name(role)] = str(entity_iri(base, link))
        for link in cmd.entities:
            entities[link.token] = {"iri": str(entity_iri(base, link)), "class": str(link.term) if link.term else None}

    def stamp(when):
        return when.isoformat() if when is not None else None

    return {
        "clip": str(write.iri),
        "index": write.index,
        "run": base + "run",
        "start_frame": clip.start_frame,
        "end_frame": clip.end_frame,
        "start": write.start,
        "end": write.end,
        "wallclock_start": stamp(clip.wallclock_start),
        "wallclock_end": stamp(clip.wallclock_end),
        "caption": clip.text,
        "confidence": clip.confidence,
        "token_probs": [float(p) for p in clip.probs],
        "named_by": clip.named_by,
        "familiarity": clip.familiarity,
        "picture": bool(getattr(clip, "picture", True)),
        "anticipation": [{"action": a, "word": w, "probability": p} for a, w, p in clip.anticipation],
        "words": [{"word": w.word, "class": w.term, "confidence": w.confidence} for w in clip.words or ()],
        "event": f"{write.iri}/event" if cmd is not None else None,
        "action": str(cmd.action.term) if cmd is not None and cmd.action.term is not None else None,
        "roles": roles,
        "entities": entities,
        "parse_error": write.error,
        "violations": [r.line() for r in rec.violations],
        "expected_next": rec.expected,
    }


class JsonLines:
    """A consumer writing each clip's `clip_json` as one line to `sink`, flushed at once."""

    def __init__(self, sink: IO[str], base: str):
        self.sink, self.base = sink, base

    def __call__(self, rec: ClipRecord) -> None:
        self.sink.write(json.dumps(clip_json(rec, self.base)) + "\n")
        self.sink.flush()


class NQuadsEcho:
    """A `DynamicGraph.on_write` hook writing every TriG text stored as N-Quads lines to `sink`."""

    def __init__(self, sink: IO[str]):
        self.sink = sink

    def __call__(self, text: str) -> None:
        import pyoxigraph as ox

        quads = ox.parse(text.encode(), ox.RdfFormat.TRIG)
        self.sink.write(ox.serialize(quads, format=ox.RdfFormat.N_QUADS).decode())
        self.sink.flush()


@dataclass
class RunReport:
    """What a caption run did: counts, the time it took and each clip's latency."""

    source: str
    base: str
    clips: int = 0
    frames: int = 0
    seconds: float = 0.0
    latencies: list[float] = field(default_factory=list)  # last frame decoded -> triples stored, s
    violations: int = 0
    dropped: int = 0
    interrupted: bool = False
    out: str | None = None
    withheld: int = 0  # clips left out for a confidence below min_confidence
    no_picture: int = 0  # clips whose frames showed no scene (blank or noise)
    perceived: int = 0  # clips the model found unfamiliar, named by perception through the ontology
    min_confidence: float | None = None

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def summary(self) -> str:
        lat = sorted(self.latencies)
        p50 = lat[len(lat) // 2] * 1000 if lat else 0.0
        text = (f"captioned {self.clips} clips ({self.frames} frames) of {self.source} in {self.seconds:.1f} s, "
                f"{self.fps:.0f} frames/s, clip latency p50 {p50:.0f} ms")
        if self.dropped:
            text += f", {self.dropped} frames dropped to keep real time"
        if self.withheld:
            text += f", {self.withheld} clips below confidence {self.min_confidence:g} left out"
        if self.no_picture:
            text += (f", {self.no_picture} clips with no picture (blank or noise: is the lens covered, "
                     "the camera dead?)")
        if self.perceived:  # the model's words were not kept: say so, and where to read what that means
            text += (f", {self.perceived} clips unlike the model's training frames named by perception "
                     "(docs/real-video.md)")
        if self.out:
            text += f"; wrote {self.out}"
        return text


def picture_notice(clip: ClipObservation, picture: bool) -> str:
    """The line said when a run's picture is lost (`picture` False) or comes back, at this clip."""
    where = f"clip {clip.index} ({clip.end:.1f} s)"
    if picture:
        return f"rsk: note: {where}: the picture is back"
    return f"rsk: warning: {where}: no picture (blank or noise): is the lens covered, the camera dead?"


def output_format(emit: str | None, out: Path | None, store: str | None) -> str | None:
    """The format a run writes (None: only the store), from --emit, else --out's suffix, else ttl;
    UsageError for combinations that cannot work."""
    if out is not None and store is not None:
        raise UsageError("--out and --store exclude each other: write a file or a store")
    if emit is not None and emit not in RUN_FORMATS:
        raise UsageError(f"--emit {emit}: use one of {', '.join(RUN_FORMATS)}")
    if emit is None and out is not None:
        emit = SUFFIX_FORMAT.get(out.suffix.lower())
        if emit is None:
            raise UsageError(f"{out}: cannot tell the format from the suffix; add --emit")
    if emit is None and store is None:
        emit = "ttl"
    if store is not None and emit not in (None, "jsonl"):
        raise UsageError("with --store only --emit jsonl goes to stdout; the store holds the RDF "
                         "(export it with `rsk merge STORE -o FILE`)")
    return emit


def write_atomic(path: Path, data: bytes) -> None:
    """Write a file under a hidden name and rename it: a failed run never leaves half a file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UsageError(f"{path}: cannot write the output ({exc.strerror or exc}); pick another path") from None


def record_run(
    clips: "ClipStream | Callable[[], ClipStream]",
    *,
    emit: str | None = None,
    out: Path | None = None,
    store: str | None = None,
    validate: bool = False,
    base: str | None = None,
    sink: IO[str] | None = None,
    on_result: Callable[[Any], Any] | None = None,
    expect: bool = False,
    min_confidence: float | None = None,
    on_notice: Callable[[str], Any] | None = None,
    agents: str | Sequence[str] | None = None,
    transitions: Path | None = None,
    on_summary: Callable[[str], Any] | None = None,
) -> RunReport:
    """Record a caption run into a file, stdout (`sink`) or a store; returns what was done.

    clips: the run's ClipStream, or a function opening it (called once the outputs are checked,
    so a usage error is reported before a camera or a model is loaded). emit: an rdflib format
    name or jsonl (default: from `out`'s suffix, else ttl; with `store`, only jsonl). store: a
    store directory or endpoint, written one transaction (or request) per clip. validate: run
    the streaming SHACL check on each clip, each result handed to `on_result`. expect: after each
    clip, the next step the online tracker expects, written as the clip's rs:expectedNext and in its
    JSON line (rsk.kb.episodes.expectation). Nothing is opened
    for writing before the stream is open, so a bad input never clobbers an earlier output;
    Ctrl-C stops cleanly, with every clip recorded so far in the output (`interrupted`).
    min_confidence: clips whose confidence is below it are not recorded, only counted (`withheld`).
    on_notice: handed a line when the picture is lost (a clip of blank or noisy frames after one with a
    scene, or the first clip) and when it comes back, so that a covered lens is seen while it lasts.
    agents: the agents known to work where the camera is, for the expected next step: words, or the
    comma-separated text of `rsk caption --agents` (checked against the ontology before anything is written).
    transitions: a transition table file of one's own tasks for the expected next step (TaskGrammar.from_file,
    read before anything is opened). on_summary: handed the run's summary line when it ends (`interrupted: `
    before it when Ctrl-C stopped it).
    """
    workcell = agents
    if isinstance(agents, str):
        from rsk.kb.episodes.decoder import parse_workcell

        workcell = parse_workcell(agents)
    grammar = None
    if transitions is not None:
        from rsk.kb.episodes.grammar import TaskGrammar

        grammar = TaskGrammar.from_file(transitions)
    if min_confidence is not None and not 0.0 <= min_confidence <= 1.0:
        raise UsageError(f"--min-confidence {min_confidence:g}: a probability, 0 to 1")
    emit = output_format(emit, out, store)
    if emit is not None and out is None and sink is None:
        raise UsageError("nowhere to write the run: give out (a file) or sink (a text stream)")
    check_writable(out, "--out")  # before anything is captioned
    if out is not None and emit in STREAMED:
        _note_stale_partials(out)
    stream = clips() if callable(clips) else clips
    target = None
    try:  # everything that can fail on bad input, before any output file is opened
        # A camera makes two clips a second: one transaction each puts every clip in RocksDB the
        # moment it is captioned, where `rsk serve` and the next reader find it.
        target = open_store(store, durability=Durability.transaction if store is not None else None)
        graph = DynamicGraph(target, base=base, source=stream.source, model=stream.model, fps=stream.fps)
        check = StreamCheck(on_result=on_result) if validate else None
    except BaseException:
        stream.close()
        if target is not None:
            target.close()
        raise
    report = RunReport(source=stream.source, base=graph.base, out=str(out) if out is not None else store,
                       min_confidence=min_confidence)
    streaming = emit in STREAMED
    # Streamed under a name of this run's own: a killed run's clips are never overwritten by the next.
    partial = out.with_name(f".{out.name}.{os.getpid()}.partial") if out is not None and streaming else None
    text_sink: IO[str] | None = None
    if streaming:  # a file is streamed under a hidden name and renamed at the end: never half-replaced
        text_sink = sink if partial is None else open(partial, "w", encoding="utf-8")
    consumers: list[Consumer] = [check] if check is not None else []
    if expect:
        from rsk.kb.episodes.expectation import Expectations

        consumers.append(Expectations(graph, grammar, workcell=workcell))
    if emit == "jsonl":
        consumers.append(JsonLines(text_sink, graph.base))
    if emit == "nquads":
        graph.on_write.append(NQuadsEcho(text_sink))
    started = time.perf_counter()

    def confident(clips: Iterable[ClipObservation]) -> Iterator[ClipObservation]:
        had_picture = True
        for clip in clips:
            picture = bool(getattr(clip, "picture", True))
            report.no_picture += not picture
            report.perceived += getattr(clip, "named_by", None) == "perception"
            if on_notice is not None and picture != had_picture:
                on_notice(picture_notice(clip, picture))
            had_picture = picture
            if min_confidence is not None and clip.confidence < min_confidence:
                report.withheld += 1
                continue
            yield clip

    try:
        for rec in record(confident(stream), graph, consumers):
            captured = rec.observation.captured
            report.latencies.append(time.perf_counter() - captured if captured is not None else 0.0)
            report.clips += 1
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        report.seconds = time.perf_counter() - started
        report.frames = int(getattr(stream, "frames", 0))
        report.dropped = int(getattr(stream, "dropped", 0))
        report.violations = check.violations if check is not None else 0
        stream.close()
        try:
            graph.finish()  # prov:endedAtTime; the store stays open for serialising
            if not streaming and emit is not None and report.clips:
                from rsk.kb.graph.sources import serialize

                data = serialize(target, emit)
                if out is not None:
                    write_atomic(out, data)
                elif sink is not None:
                    sink.write(data.decode())
                    sink.flush()
        finally:
            if partial is not None:
                text_sink.close()
                if report.clips:
                    partial.replace(out)
                else:
                    partial.unlink()
            target.close()
        if out is not None and not out.exists():
            report.out = None  # nothing was written: never say it was
    if on_summary is not None:
        on_summary(("interrupted: " if report.interrupted else "") + report.summary())
    return report


def _note_stale_partials(out: Path) -> None:
    """Say where a killed run's streamed clips are (they are kept, never overwritten)."""
    for stale in sorted(out.parent.glob(f".{out.name}.*partial")):
        warnings.warn(RskNote(f"{stale} holds the clips of an interrupted run (kept; rename it to a .nq/.jsonl "
                              "name to use it, or delete it)"))
