"""`rsk caption SOURCE`: caption a video, camera, frame folder or bag clip by clip into the dynamic graph.

    rsk caption examples/pour.mp4 --emit ttl --out build_demo.ttl

The one place where the captioner meets the knowledge base (neither imports the other): each
captioned clip goes through `DynamicGraph.add_clip` the moment it is ready; `--validate` runs the
streaming SHACL check on it; `--emit nquads` and `--emit jsonl` write each clip as it is stored,
the other formats are written once, atomically, at the end (or on Ctrl-C).
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import IO, Any, Optional

import typer

from rsk.cli.common import EXIT_CODES_HELP, Runtime, command, write_output
from rsk.errors import UsageError


class CaptionEmit(str, Enum):
    """Output formats of `rsk caption`: rdflib format names, plus jsonl (one JSON object per clip)."""

    ttl = "ttl"
    trig = "trig"
    nquads = "nquads"
    nt = "nt"
    json_ld = "json-ld"
    jsonl = "jsonl"


SUFFIX_EMIT = {
    ".ttl": CaptionEmit.ttl, ".trig": CaptionEmit.trig, ".nq": CaptionEmit.nquads, ".nquads": CaptionEmit.nquads,
    ".nt": CaptionEmit.nt, ".jsonld": CaptionEmit.json_ld, ".json": CaptionEmit.json_ld, ".jsonl": CaptionEmit.jsonl,
}
STREAMED = (CaptionEmit.nquads, CaptionEmit.jsonl)  # written clip by clip; the rest once at the end


@dataclass
class CaptionRun:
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
        if self.out:
            text += f"; wrote {self.out}"
        return text


def clip_json(write: Any, clip: Any, base: str, violations: list | None = None) -> dict:
    """The JSON-lines record of one stored clip (schema in docs/robots.md): times, caption,
    confidence, the event with its roles and every entity's IRI and class."""
    from rsk.kb.ontology.command import entity_iri

    cmd = write.command
    roles: dict[str, str] = {}
    entities: dict[str, dict[str, str | None]] = {}
    if cmd is not None:
        for role, link in cmd.roles.items():
            roles[str(role).rsplit("#", 1)[-1]] = str(entity_iri(base, link))
        for link in cmd.entities:
            entities[link.token] = {"iri": str(entity_iri(base, link)), "class": str(link.term) if link.term else None}
    caption = clip.caption

    def stamp(when):
        return when.isoformat() if when is not None else None

    return {
        "clip": str(write.iri),
        "index": write.index,
        "run": base + "run",
        "start_frame": caption.start_frame,
        "end_frame": caption.end_frame,
        "start": write.start,
        "end": write.end,
        "wallclock_start": stamp(clip.wallclock_start),
        "wallclock_end": stamp(clip.wallclock_end),
        "caption": caption.text,
        "confidence": caption.confidence,
        "token_probs": [float(p) for p in caption.probs],
        "event": f"{write.iri}/event" if cmd is not None else None,
        "action": str(cmd.action.term) if cmd is not None and cmd.action.term is not None else None,
        "roles": roles,
        "entities": entities,
        "parse_error": write.error,
        "violations": [r.line() for r in violations or []],
    }


def _output_store(inner):
    """The dynamic graph's store, kept open after `DynamicGraph.close` (so it can still be
    serialised) and, once given a `sink` (`--emit nquads`), echoing every write as N-Quads lines."""
    import pyoxigraph as ox

    from rsk.kb.graph.store import Store

    class OutputStore(Store):
        location = inner.location
        writable = inner.writable
        sink: IO[str] | None = None

        def write(self, body: str) -> None:
            inner.write(body)
            if self.sink is not None:
                quads = ox.parse(body, ox.RdfFormat.TRIG)
                self.sink.write(ox.serialize(quads, format=ox.RdfFormat.N_QUADS).decode())
                self.sink.flush()

        def query(self, sparql: str, timeout: float | None = None):
            return inner.query(sparql, timeout)

        def update(self, sparql: str, timeout: float | None = None) -> None:
            inner.update(sparql, timeout)

        def quads(self):
            return inner.quads()

    return OutputStore()


def _validator_hook(errors: IO[str], run: CaptionRun, last: dict):
    from rdflib import Graph

    from rsk.kb.ontology.command import entity_iri
    from rsk.kb.rules.shacl import StreamValidator

    validator = StreamValidator()
    context = Graph()  # the run and the model, described once (with the first clip), true of every clip

    def check(write) -> None:
        base = str(write.iri).rsplit("clip/", 1)[0]
        for s, p, o in write.metadata:
            if str(s) == base + "run" or str(s).startswith("urn:rsk:model:"):
                context.add((s, p, o))
        clip_graph = Graph()
        clip_graph += write.graph
        clip_graph += write.metadata
        clip_graph += context
        cmd = write.command
        action = cmd.action.term if cmd is not None else None
        roles = {}
        if cmd is not None:
            roles = {role: (entity_iri(base, link), link.term) for role, link in cmd.roles.items() if link.term is not None}
        results = validator.check_clip(write.iri, write.index, write.start, write.end, action, roles, graph=clip_graph)
        for result in results:
            print(result.line(), file=errors, flush=True)
        run.violations += sum(r.severity == "Violation" for r in results)
        last["violations"] = results

    return check


def run_caption(
    source: str,
    checkpoint: Path | None = None,
    emit: CaptionEmit | None = None,
    out: Path | None = None,
    store: str | None = None,
    attention_video: Path | None = None,
    validate: bool = False,
    realtime: bool = False,
    base: str | None = None,
    window: int | None = None,
    tail: bool = False,
    topic: str | None = None,
    backbone_weights: Path | None = None,
    runtime: str = "onnx",
    progress: bool = True,
    stdout: IO[str] | None = None,
    stderr: IO[str] | None = None,
) -> CaptionRun:
    """Caption SOURCE into the dynamic graph and the chosen output; returns what was done.

    Nothing is opened for writing before the checkpoint, the source and the backbone have loaded,
    so a bad input never clobbers an earlier output.
    """
    from rsk.captioner.stream import open_source  # light: numpy only

    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    if out is not None and store is not None:
        raise UsageError("--out and --store exclude each other: write a file or a store")
    if emit is None and out is not None:
        emit = SUFFIX_EMIT.get(out.suffix.lower())
        if emit is None:
            raise UsageError(f"{out}: cannot tell the format from the suffix; add --emit")
    if emit is None and store is None:
        emit = CaptionEmit.ttl
    if store is not None and emit not in (None, CaptionEmit.jsonl):
        raise UsageError("with --store only --emit jsonl goes to stdout; the store holds the RDF "
                         "(export it with `rsk merge STORE FILE`)")
    if window is not None and window < 1:
        raise UsageError(f"--window {window}: must be at least 1 frame")

    src = open_source(source, realtime=realtime, topic=topic)  # first: a bad source fails before the model loads

    try:
        from tqdm import tqdm

        from rsk.captioner.attention_video import AttentionVideo
        from rsk.captioner.backbone import load_backbone
        from rsk.captioner.pipeline import caption_stream
        from rsk.captioner.runtime import load_captioner
        from rsk.kb.graph.dynamic_graph import DynamicGraph
        from rsk.kb.graph.sources import serialize
        from rsk.kb.graph.store import open_store

        model = load_captioner(checkpoint, runtime=runtime)
        backbone = load_backbone(model.backbone.get("name") or "efficientnet-lite0", runtime=runtime,
                                 weights=backbone_weights)
    except BaseException:  # release a camera or file opened above
        getattr(src, "close", lambda: None)()
        raise

    streaming = emit in STREAMED
    inner = None
    try:  # everything that can fail on bad input, before any output file is opened
        inner = open_store(store)
        kept = _output_store(inner)
        dg = DynamicGraph(kept, base=base, source=source, model=f"urn:rsk:model:{model.sha256_12}", fps=src.fps)
        run = CaptionRun(source=str(source), base=dg.base, out=str(out) if out is not None else store)
        last: dict[str, Any] = {}
        dg.on_clip.append(lambda write: last.__setitem__("write", write))
        if validate:
            dg.on_clip.append(_validator_hook(stderr, run, last))
        video = AttentionVideo(attention_video, src.fps) if attention_video is not None else None
    except BaseException:
        getattr(src, "close", lambda: None)()
        if inner is not None:
            inner.close()
        raise
    sink: IO[str] | None = None
    partial = out.with_name(f".{out.name}.partial") if out is not None and streaming else None
    if streaming:  # a file is streamed under a hidden name and renamed at the end: never half-replaced
        sink = stdout if partial is None else open(partial, "w", encoding="utf-8")
    if emit is CaptionEmit.nquads:
        kept.sink = sink
    bar = tqdm(total=getattr(src, "frame_count", None), unit="frame", desc="caption", file=stderr,
               disable=not progress, mininterval=0.5, leave=False)

    def frame_seen(_frame) -> None:
        run.frames += 1
        bar.update(1)

    started = time.perf_counter()
    try:
        for clip in caption_stream(src, model, backbone=backbone, window=window, tail=tail,
                                   keep_images=video is not None, on_frame=frame_seen):
            attention_file = None
            if video is not None:
                video.write(clip)
                attention_file = f"{video.path}#t={clip.start_seconds:.3f},{clip.end_seconds:.3f}"
            last.clear()
            caption = clip.caption
            dg.add_clip(caption.text, caption.start_frame, caption.end_frame, clip.fps,
                        confidence=caption.confidence, token_probs=caption.probs,
                        wallclock_start=clip.wallclock_start, wallclock_end=clip.wallclock_end,
                        attention_file=attention_file)
            run.latencies.append(time.perf_counter() - clip.captured)
            run.clips += 1
            if emit is CaptionEmit.jsonl:
                record = clip_json(last["write"], clip, dg.base, last.get("violations"))
                sink.write(json.dumps(record) + "\n")
                sink.flush()
            bar.set_postfix_str(f"clips={run.clips} {caption.text[:40]}", refresh=False)
    except KeyboardInterrupt:
        run.interrupted = True
    finally:
        run.seconds = time.perf_counter() - started
        run.dropped = getattr(src, "dropped", 0)
        bar.close()
        if video is not None:
            video.close()
        try:
            dg.close()  # prov:endedAtTime; the output store stays open for serialising
            if not streaming and emit is not None and run.clips:
                write_output(serialize(kept, emit.value), out)
        finally:
            if partial is not None:
                sink.close()
                if run.clips:
                    partial.replace(out)
                else:
                    partial.unlink()
            inner.close()
    return run


@command
def caption(
    source: str = typer.Argument(..., help="A video file (mp4, avi, GIF, ...), an image glob, a camera index, "
                                 "an RS-RGBD frame folder (<video>/<i>_rgb.png) or a ROS/RealSense bag."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help="A checkpoint from `rsk train` (best.pt, or its ONNX form best.onnx.zip); the shipped one if absent."),
    emit: Optional[CaptionEmit] = typer.Option(None, "--emit", help="ttl, trig, nquads, nt, json-ld or jsonl (one JSON object per clip); from --out's suffix, else ttl."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write the graph to FILE (atomically; nquads/jsonl clip by clip) instead of stdout."),
    store: Optional[str] = typer.Option(None, "--store", help="Write into a store directory or SPARQL endpoint URL, one transaction per clip."),
    attention_video: Optional[Path] = typer.Option(None, "--attention-video", help="Write OUT.mp4: each frame with its attention map and caption."),
    validate: bool = typer.Option(False, "--validate", help="Check each clip with the streaming SHACL shapes; violations on stderr, exit 1 if any."),
    realtime: bool = typer.Option(False, "--realtime", help="Keep up with the source's frame rate: a camera drops frames when behind, a file is read at its rate."),
    base: Optional[str] = typer.Option(None, "--base", help="Base IRI of the run's clips and entities (default urn:rsk:run:<utc>-<hex>/)."),
    window: Optional[int] = typer.Option(None, "--window", help="Frames per clip, L (the checkpoint's, 30, if absent); a clip every floor(L/2) frames."),
    tail: bool = typer.Option(False, "--tail", help="Also caption the frames after the last full clip (and videos shorter than one window)."),
    topic: Optional[str] = typer.Option(None, "--topic", help="Image topic of a ROS bag (the only one if absent)."),
    backbone_weights: Optional[Path] = typer.Option(None, "--backbone-weights", help="Weights file for a resnet50 checkpoint (torchvision format)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar with frames/s on stderr (when it is a terminal)."),
    runtime: Runtime = typer.Option(Runtime.onnx, "--runtime", help="onnx: backbone and model on onnxruntime, no torch needed (a .pt is exported once, cached); torch: both in PyTorch, the reference."),
) -> None:
    """Caption a video stream into the time-stamped dynamic knowledge graph, clip by clip.

    Ctrl-C stops cleanly: every clip captioned so far is in the output (exit 130).
    """
    run = run_caption(source, checkpoint, emit, out, store, attention_video, validate, realtime, base, window,
                      tail, topic, backbone_weights, runtime=runtime.value, progress=progress and sys.stderr.isatty())
    typer.echo(("interrupted: " if run.interrupted else "") + run.summary(), err=True)
    if run.interrupted:
        raise typer.Exit(130)
    if run.violations:
        raise typer.Exit(1)


caption.__doc__ = (caption.__doc__ or "").rstrip() + "\n\n" + EXIT_CODES_HELP
