"""The dynamic knowledge graph: one named graph per captioned clip, with time and provenance.

    dg = DynamicGraph("build/run.oxigraph"); dg.add_clip("wam grasp glass_cup", 0, 29, 30.0)

Per clip k of a run (IRIs under the run base, default `urn:rsk:run:<utc>-<hex>/`):
the named graph `<base>clip/<k>` holds the event `<base>clip/<k>/event` (its action class, roles
and rs:observedIn the clip), the paper's binary edges between the run's entity individuals
`<base>entity/<token>` and their types and labels; the default graph holds the clip's metadata
(frame range, start/end seconds, an OWL-Time interval, caption, confidence, PROV-O run and
model, and the run's state when the clip started: rsk.kb.graph.state); the named graph
`<base>ontology` holds G_e of every mentioned term, written once.

Writes are TriG text built from templates (the clip metadata from one per-run template; the clip
graph from one per distinct caption, since captions repeat and each sentence is parsed and
linked once). They go to the store as one request, one transaction, or (on disk) one append to
the store's crash-safe clip log per clip: a run killed mid-stream keeps every clip it finished.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
import secrets
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from rdflib import RDF, BNode, Dataset, Graph, URIRef

from rsk.errors import ParseError, RskError, UsageError
from rsk.kb.graph.allen import Interval, holds_during
from rsk.kb.graph.state import ClipEvent, RunState, read_runs, replay, state_ntriples, store_pairs
from rsk.kb.graph.store import Durability, Store, open_store, trig_body
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex
from rsk.kb.rdf import PROV_NS as PROV
from rsk.kb.rdf import RDF_NS, RDFS_NS
from rsk.kb.rdf import RS_NS as RS
from rsk.kb.rdf import TIME_NS as TIME
from rsk.kb.rdf import XSD_NS as XSD
from rsk.kb.rdf import nt_double, nt_string, nt_term, term_value

if TYPE_CHECKING:
    from rsk.clip import ClipObservation

RDF_TYPE = RDF_NS + "type"
RDFS_LABEL = RDFS_NS + "label"
RDFS_COMMENT = RDFS_NS + "comment"
ROLES = ("hasAgent", "hasPatient", "hasSource", "hasDestination", "hasInstrument")
_PLACEHOLDER = "urn:rsk:placeholder:event"
_CLOCK_COMMENT = nt_string("the run's stream clock: seconds since the first frame of its video or camera")
_SAFE_TOKEN = set('<>"{}|^`\\ \t\n\r')


def new_base(now: datetime | None = None) -> str:
    """A fresh run base IRI: `urn:rsk:run:<UTC timestamp>-<6 hex>/`."""
    now = now or datetime.now(timezone.utc)
    return f"urn:rsk:run:{now.strftime('%Y%m%dT%H%M%SZ')}-{secrets.token_hex(3)}/"


def model_iri(checkpoint: str | Path | bytes) -> str:
    """`urn:rsk:model:<first 12 hex of sha256>` of a checkpoint file (or its bytes)."""
    h = hashlib.sha256()
    if isinstance(checkpoint, bytes):
        h.update(checkpoint)
    else:
        with open(checkpoint, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return f"urn:rsk:model:{h.hexdigest()[:12]}"


def _check_base(base: str) -> str:
    if not base or any(ch in _SAFE_TOKEN for ch in base):
        raise UsageError(f"--base {base!r}: not a usable IRI (no spaces, <, >, quotes or braces)")
    if ":" not in base:
        raise UsageError(f"--base {base!r}: needs a scheme, e.g. urn:rsk:run:my-run/ or https://...")
    if not base.endswith(("/", "#", ":")):
        base += "/"
    return base


_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]+:")


def _source_term(source: str) -> str:
    """What the run used: an IRI when it is one (urn:, http:, file:), else a string literal
    (a file path, a camera index)."""
    if _SCHEME.match(source) and not any(ch in _SAFE_TOKEN for ch in source):
        return f"<{source}>"
    return nt_string(source)


def anticipation_literal(anticipation: Sequence[tuple[str, str, float]]) -> str:
    """A clip's rs:anticipation: a JSON list of [action, word, probability] as a string literal."""
    return nt_string(json.dumps([[str(a), str(w), round(float(p), 6)] for a, w, p in anticipation]))


def _probabilities(probs) -> str:
    """A JSON list of floats as a string literal (what json.dumps writes, faster when finite)."""
    values = [float(p) for p in probs]
    if all(map(math.isfinite, values)):
        return '"[' + ", ".join(map(repr, values)) + ']"'
    return nt_string(json.dumps(values))



def _stamp(when: datetime) -> str:
    if when.tzinfo is None:  # a naive wall clock is taken as UTC
        when = when.replace(tzinfo=timezone.utc)
    return f'"{when.isoformat()}"^^<{XSD}dateTimeStamp>'


@dataclass
class _Caption:
    """What one distinct caption sentence contributes, with the event IRI left as a placeholder."""

    graph_text: str  # N-Triples statements of the clip graph, " .\n"-joined, placeholder event
    terms: tuple  # ontology terms it mentions (for G_e)
    command: Any  # rsk.kb.command.Command, or None when the caption did not parse
    error: str | None = None
    event: ClipEvent = ClipEvent()  # what the run's state needs of its event


@dataclass
class ClipWrite:
    """One written clip, handed to every `on_clip` hook; the rdflib graphs are built on demand."""

    iri: URIRef
    index: int
    start: float
    end: float
    caption: str
    command: Any
    error: str | None
    _graph_text: str
    _meta_text: str  # the clip's metadata statements, in Turtle
    _graph: Graph | None = None
    _metadata: Graph | None = None

    @property
    def graph(self) -> Graph:
        """The clip's named graph (event, edges, types) as an rdflib Graph."""
        if self._graph is None:
            self._graph = Graph(identifier=self.iri)
            if self._graph_text:
                self._graph.parse(data=self._graph_text + " .\n", format="nt")
        return self._graph

    @property
    def metadata(self) -> Graph:
        """The clip's default-graph metadata (time, provenance, caption, confidence, start state)."""
        if self._metadata is None:
            self._metadata = Graph()
            self._metadata.parse(data=self._meta_text, format="turtle")
        return self._metadata

    @property
    def turtle(self) -> str:
        """The clip's named graph and metadata as one Turtle text (full IRIs, no prefixes): what
        a SHACL engine validates, without building rdflib graphs."""
        return self._meta_text + (self._graph_text + " .\n" if self._graph_text else "")


@dataclass(frozen=True)
class Fact:
    """A triple of the clip graphs and the interval over which consecutive clips asserted it."""

    subject: str
    predicate: str
    object: str
    start: float
    end: float
    clips: tuple[str, ...]

    @property
    def interval(self) -> Interval:
        return Interval(self.start, self.end)


@dataclass
class EventRecord:
    event: str
    clip: str
    index: int
    run: str
    start: float
    end: float
    types: list[str]
    roles: dict[str, str] = field(default_factory=dict)  # role local name -> entity IRI
    caption: str | None = None
    confidence: float | None = None


class DynamicGraph:
    """A run writing captioned clips into a store, and the time-aware questions asked of it.

    store: a Store, or what `open_store` opens: a directory (embedded, created if new), an
    http(s) endpoint, or None (memory). durability: for a store opened here (see
    `rsk.kb.graph.store.Durability`; None: the backend's default).
    base: the run's base IRI (default a fresh `urn:rsk:run:<utc>-<hex>/`); reusing a base goes on
    numbering after the clips already stored for it. ontology: an rdflib Graph to link tokens and
    draw G_e from (the bundled ontology by default). on_clip: callables run after each clip is
    stored, with its ClipWrite (e.g. a streaming SHACL check); on_write: callables given every
    TriG text written to the store, in order (e.g. an N-Quads echo).
    """

    def __init__(
        self,
        store: Store | str | Path | None = None,
        base: str | None = None,
        ontology: Graph | None = None,
        *,
        source: str | None = None,
        model: str | None = None,
        fps: float | None = None,
        started: datetime | None = None,
        knowledge: bool = True,
        durability: Durability | str | None = None,
    ):
        self.store = open_store(store, durability=durability)
        self.base = _check_base(base) if base else new_base()
        self.run = URIRef(self.base + "run")
        self.ontology = ontology
        self.source = source
        self.model = model
        self.fps = fps
        self.started = started or datetime.now(timezone.utc)
        self.knowledge = knowledge
        self.on_clip: list[Callable[[ClipWrite], Any]] = []
        self.on_write: list[Callable[[str], Any]] = []  # every TriG text written, in order
        self._finished = False
        self._captions: dict[str, _Caption] = {}
        self._terms_written: set = set()
        self._components_written: set = set()
        self._pending_components: set = set()
        self._linker = None
        self._run_written = False
        self._run_fps: float | None = None
        self._meta_template: str | None = None
        self._next = 0
        self._state = RunState()
        if base:
            self._resume()

    # --- writing ---------------------------------------------------------------------------

    def _resume(self) -> None:
        rows = self.store.query(
            f"SELECT (MAX(?k) AS ?m) WHERE {{ ?c <{RS}inRun> <{self.run}> ; <{RS}clipIndex> ?k }}"
        ).rows
        if rows and rows[0][0] is not None:
            self._next = int(term_value(rows[0][0])) + 1
            self._run_written = True
            fps = self.store.query(f"SELECT ?f WHERE {{ <{self.run}> <{RS}fps> ?f }}").rows
            self._run_fps = float(term_value(fps[0][0])) if fps else None
            self._state = replay(read_runs(store_pairs(self.store)), str(self.run))

    @property
    def clips_written(self) -> int:
        return self._next

    def _linker_for(self):
        if self._linker is None:
            from rsk.kb.ontology.linking import Linker

            self._linker = Linker.for_graph(self.ontology) if self.ontology is not None else Linker.default()
        return self._linker

    def _caption(self, text: str) -> _Caption:
        entry = self._captions.get(text)
        if entry is not None:
            return entry
        from rsk.kb.ontology.command import command_graph, knowledge_terms, parse

        try:
            command = parse(text, self._linker_for())
            if any(ch in _SAFE_TOKEN for tok in command.tokens for ch in tok):
                raise ParseError(f"{text!r}: a word holds a character not allowed in an IRI")
        except ParseError as exc:
            entry = _Caption("", (), None, str(exc))
        else:
            graph = command_graph(command, self.base, event=URIRef(_PLACEHOLDER))
            lines = sorted(f"{nt_term(s)} {nt_term(p)} {nt_term(o)}" for s, p, o in graph)
            event = ClipEvent.of(graph.objects(URIRef(_PLACEHOLDER), RDF.type),
                                 ((p, o) for p, o in graph.predicate_objects(URIRef(_PLACEHOLDER))))
            entry = _Caption(" .\n".join(lines), knowledge_terms(command), command, event=event)
        self._captions[text] = entry
        return entry

    def _knowledge_lines(self, terms) -> list[str]:
        """G_e triples of terms not yet written in this run, each bnode component once."""
        new = [t for t in terms if t not in self._terms_written]
        if not new or not self.knowledge:
            return []
        from rsk.kb.ontology.knowledge import entity_triples

        lines: list[str] = []
        for term in new:
            try:
                triples = entity_triples(term, self.ontology)
            except RskError:  # a term the ontology does not describe has no G_e
                triples = frozenset()
            for component in _bnode_components(triples):
                if component in self._components_written or component in self._pending_components:
                    continue
                lines.extend(f"{nt_term(s)} {nt_term(p)} {nt_term(o)}" for s, p, o in component)
                self._pending_components.add(component)
        return lines

    def _template(self) -> str:
        """The metadata every clip has: one %-format template in Turtle/TriG syntax (subjects
        grouped with `;`, bare integers), which an embedded load, the clip log and a remote
        `INSERT { } WHERE { }` all read. Formatting one string is the cheapest way to build it."""
        if self._meta_template is None:
            esc = lambda iri: "<" + iri.replace("%", "%%") + ">"  # noqa: E731 - a base may hold %
            c = esc(self.base + "clip/")[:-1] + "%(k)s"  # "<base/clip/%(k)s", closed below
            run, clock = esc(self.base + "run"), esc(self.base + "clock")
            self._meta_template = (
                f"{c}> a <{RS}Clip> ;\n"
                f"  <{RS}clipIndex> %(k)s ;\n"
                f"  <{RS}inRun> {run} ;\n"
                f"  <{RS}startFrame> %(sf)s ;\n"
                f"  <{RS}endFrame> %(ef)s ;\n"
                f"  <{RS}startSeconds> %(s)s ;\n"
                f"  <{RS}endSeconds> %(e)s ;\n"
                f"  <{RS}captionText> %(cap)s ;\n"
                f"  <{PROV}wasGeneratedBy> {run} ;\n"
                f"  <{TIME}hasBeginning> {c}/begin> ;\n"
                f"  <{TIME}hasEnd> {c}/end> .\n"
                # OWL-Time on the run's own clock. The position is named, not a blank node: a
                # clip body holds no blank node, so replaying it (crash recovery of the clip log)
                # or merging runs never duplicates one. Their types (time:Instant,
                # time:TimePosition) are entailed by the ranges of time:hasBeginning/hasEnd and
                # time:inTimePosition, so they are not stored.
                f"{c}/begin> <{TIME}inTimePosition> {c}/begin/position> .\n"
                f"{c}/begin/position> <{TIME}numericPosition> %(s)s ;\n  <{TIME}hasTRS> {clock} .\n"
                f"{c}/end> <{TIME}inTimePosition> {c}/end/position> .\n"
                f"{c}/end/position> <{TIME}numericPosition> %(e)s ;\n  <{TIME}hasTRS> {clock} .\n"
            )
        return self._meta_template

    def _run_lines(self) -> list[str]:
        r = f"<{self.run}>"
        clock = f"<{self.base}clock>"
        lines = [
            f"{r} <{RDF_TYPE}> <{RS}Run>",
            f"{r} <{RDF_TYPE}> <{PROV}Activity>",
            f'{r} <{PROV}startedAtTime> "{self.started.isoformat()}"^^<{XSD}dateTime>',
            f"{r} <{RS}fps> {nt_double(self._run_fps)}",
            f"{clock} <{RDF_TYPE}> <{TIME}TRS>",
            f"{clock} <{RDFS_COMMENT}> {_CLOCK_COMMENT}",
        ]
        if self.source is not None:
            lines.append(f"{r} <{PROV}used> {_source_term(self.source)}")
        if self.model:
            m = f"<{self.model}>"
            lines += [
                f"{m} <{RDF_TYPE}> <{RS}Model>",
                f"{m} <{RDF_TYPE}> <{PROV}SoftwareAgent>",
                f"{r} <{PROV}wasAssociatedWith> {m}",
            ]
        return lines

    def add_clip(
        self,
        caption: str,
        start_frame: int,
        end_frame: int,
        fps: float,
        confidence: float | None = None,
        token_probs: list[float] | None = None,
        wallclock_start: datetime | None = None,
        wallclock_end: datetime | None = None,
        attention_file: str | None = None,
        strict: bool = False,
        *,
        start: float | None = None,
        end: float | None = None,
        anticipation: Sequence[tuple[str, str, float]] = (),
    ) -> URIRef:
        """Write one clip (named graph + metadata) in one write of the store; returns the clip IRI.

        start, end: the stream times (seconds) of the clip's first and last frame on the source's
        own clock (bag header stamps, camera time); when absent, start_frame / fps and
        end_frame / fps, right only for a source whose frames come at a constant rate.
        A caption that does not parse is kept as metadata with an rdfs:comment saying why (the
        stream goes on); with `strict=True` its ParseError is raised and nothing is written.
        """
        return self._add(caption, start_frame, end_frame, fps, confidence, token_probs, wallclock_start,
                         wallclock_end, attention_file, strict, start, end, anticipation=anticipation).iri

    def add_observation(self, clip: "ClipObservation", strict: bool = False) -> ClipWrite:
        """Write one clip record of the captioner (`rsk.clip.ClipObservation`): its frame range,
        its frames' own times, wall clock, confidence, word probabilities and attention
        reference, and what its agent is about to act on. Returns what was written."""
        return self._add(clip.text, clip.start_frame, clip.end_frame, clip.fps, clip.confidence, list(clip.probs),
                         clip.wallclock_start, clip.wallclock_end, clip.attention, strict, clip.start, clip.end,
                         clip.words, clip.anticipation, familiarity=clip.familiarity,
                         picture=bool(getattr(clip, "picture", True)), named_by=clip.named_by)

    def _add(self, caption, start_frame, end_frame, fps, confidence, token_probs, wallclock_start, wallclock_end,
             attention_file, strict, start, end, senses=None, anticipation=(), *, familiarity=None, picture=True,
             named_by=None) -> ClipWrite:
        if fps <= 0:
            raise UsageError(f"fps {fps}: must be positive")
        if end_frame < start_frame or start_frame < 0:
            raise UsageError(f"frames {start_frame}..{end_frame}: need 0 <= start <= end")
        if confidence is not None and not 0.0 <= confidence <= 1.0:
            raise UsageError(f"confidence {confidence}: must lie in [0, 1]")
        entry = self._caption(caption)
        if entry.error and strict:
            raise ParseError(entry.error)
        k = self._next
        c_iri = f"{self.base}clip/{k}"
        c = f"<{c_iri}>"
        start = start_frame / fps if start is None else float(start)
        end = end_frame / fps if end is None else float(end)
        if end < start:
            raise UsageError(f"clip times {start:g}..{end:g} s: the end is before the start")
        s_lit, e_lit = nt_double(start), nt_double(end)
        meta = [self._template() % {
            "k": k, "sf": int(start_frame), "ef": int(end_frame), "s": s_lit, "e": e_lit, "cap": nt_string(caption)
        }]
        if not self._run_written:
            self._run_fps = self.fps or fps
        if fps != self._run_fps:  # a clip's frame rate is its run's (rs:fps on the run) unless stated
            meta.append(f"{c} <{RS}fps> {nt_double(fps)} .\n")
        for name, wall in (("begin", wallclock_start), ("end", wallclock_end)):
            if wall is not None:
                meta.append(f"<{c_iri}/{name}> <{TIME}inXSDDateTimeStamp> {_stamp(wall)} .\n")
        if confidence is not None:
            meta.append(f"{c} <{RS}confidence> {nt_double(confidence)} .\n")
        if token_probs is not None:
            meta.append(f"{c} <{RS}tokenProbabilities> {_probabilities(token_probs)} .\n")
        # how far the caption can be trusted, beside its confidence: how training-like the clip looked,
        # whether it showed a scene at all, and whether the model's words or perception's were kept
        if familiarity is not None:
            meta.append(f"{c} <{RS}familiarity> {nt_double(min(1.0, max(0.0, float(familiarity))))} .\n")
        if not picture:
            meta.append(f"{c} <{RS}noPicture> \"true\"^^<{XSD}boolean> .\n")
        if named_by:
            meta.append(f"{c} <{RS}namedBy> {nt_string(named_by)} .\n")
        if anticipation:
            meta.append(f"{c} <{RS}anticipation> {anticipation_literal(anticipation)} .\n")
        if self.model:
            meta.append(f"{c} <{PROV}wasAttributedTo> <{self.model}> .\n")
        if attention_file is not None:
            meta.append(f"{c} <{RS}attentionFile> {nt_string(str(attention_file))} .\n")
        if entry.error:
            meta.append(f"{c} <{RDFS_COMMENT}> {nt_string('caption did not parse: ' + entry.error)} .\n")
        meta.append(state_ntriples(c_iri, self._state.grips(entry.event)))
        if not self._run_written:
            meta.append("".join(line + " .\n" for line in self._run_lines()))
        graph_text = ""
        if entry.command is not None:
            event = f"<{c_iri}/event>"
            graph_text = entry.graph_text.replace(f"<{_PLACEHOLDER}>", event)
            graph_text = (graph_text + " .\n" if graph_text else "") + f"{event} <{RS}observedIn> {c}"
        if senses:
            graph_text = " .\n".join([t for t in (graph_text, _sense_lines(c_iri, senses)) if t])
        self._pending_components = set()
        knowledge = self._knowledge_lines(entry.terms)
        body = body_meta = "".join(meta)
        if graph_text:
            body += f"GRAPH {c} {{\n{graph_text} .\n}}\n"
        ontology = trig_body([], {f"{self.base}ontology": knowledge}) if knowledge else ""
        if ontology:  # G_e (blank nodes, a few times a run) in a transaction of its own, before the clip
            self.store.write(ontology, clips=())
            self._terms_written.update(entry.terms)
            self._components_written.update(self._pending_components)
            self._emit(ontology)
        # raises StoreError; nothing below runs and k is reused
        self.store.append_clip(body, ClipSpan(c_iri, start, end))
        self._next = k + 1
        self._state.advance(k, entry.event)
        self._run_written = True
        self._terms_written.update(entry.terms)
        self._emit(body)
        write = ClipWrite(URIRef(c_iri), k, start, end, caption, entry.command, entry.error, graph_text, body_meta)
        for hook in self.on_clip:
            hook(write)
        return write

    def annotate(self, body: str) -> None:
        """Store a TriG body about the run's clips (what is expected after one, say) in one write,
        handed to the on_write hooks as a clip's is."""
        self.store.write(body, clips=())
        self._emit(body)

    def _emit(self, text: str) -> None:
        for hook in self.on_write:
            hook(text)

    def finish(self, at: datetime | None = None) -> None:
        """Record the run's end (prov:endedAtTime, now unless `at`) when it wrote clips; the
        store stays open."""
        if self._run_written and self.store.writable and not self._finished:
            now = (at or datetime.now(timezone.utc)).isoformat()
            text = f'<{self.run}> <{PROV}endedAtTime> "{now}"^^<{XSD}dateTime> .\n'
            self.store.write(text, clips=())
            self._finished = True
            self._emit(text)

    def close(self) -> None:
        """`finish` the run and close the store."""
        try:
            self.finish()
        finally:
            self.store.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- reading ---------------------------------------------------------------------------

    @property
    def index(self) -> TimeIndex:
        """The time index of every clip in the store (the store's own, kept up to date by every
        clip written here)."""
        return self.store.index

    def graph_between(self, a: float, b: float, ontology: bool = False) -> Dataset:
        """The clip graphs whose interval meets [a, b], with their metadata (and G_e if asked)."""
        clips = self.index.between(a, b)
        ds = Dataset()
        if clips:
            values = " ".join(f"<{c}>" for c in clips)
            rows = self.store.query(f"""SELECT ?s ?p ?o ?g WHERE {{ VALUES ?c {{ {values} }}
              {{ GRAPH ?c {{ ?s ?p ?o }} BIND(?c AS ?g) }}
              UNION {{ ?c ?p ?o BIND(?c AS ?s) }}
              UNION {{ ?c <{TIME}hasBeginning>|<{TIME}hasEnd> ?s . ?s ?p ?o }}
              UNION {{ ?c (<{TIME}hasBeginning>|<{TIME}hasEnd>)/<{TIME}inTimePosition> ?s . ?s ?p ?o }}
            }}""").rows
            for s, p, o, g in rows:
                ctx = ds.graph(g) if g is not None else ds.default_graph
                ctx.add((s, p, o))
        if ontology:
            # each run's G_e lives in <base>ontology, next to its <base>run
            for (run,) in self.store.query(f"SELECT ?r WHERE {{ ?r a <{RS}Run> }}").rows:
                g = str(run)[: -len("run")] + "ontology"
                ctx = ds.graph(URIRef(g))
                for s, p, o in self.store.query(f"SELECT ?s ?p ?o WHERE {{ GRAPH <{g}> {{ ?s ?p ?o }} }}").rows:
                    ctx.add((s, p, o))
        return ds

    def facts(self, a: float, b: float, predicate: str | None = None) -> list[Fact]:
        """Triples of the clip graphs meeting [a, b], each with the interval over which
        overlapping consecutive clips asserted it (labels left out)."""
        spans = {s.clip: s for s in self.index.spans_between(a, b)}
        if not spans:
            return []
        values = " ".join(f"<{c}>" for c in spans)
        pfilter = f"VALUES ?p {{ <{predicate}> }}" if predicate else f"FILTER(?p != <{RDFS_LABEL}>)"
        rows = self.store.query(
            f"SELECT ?s ?p ?o ?g WHERE {{ VALUES ?g {{ {values} }} GRAPH ?g {{ ?s ?p ?o }} {pfilter} }}"
        ).rows
        seen: dict[tuple, list] = {}
        for s, p, o, g in rows:
            seen.setdefault((str(s), str(p), str(o)), []).append(spans[str(g)])
        out = []
        for (s, p, o), clip_spans in seen.items():
            clip_spans.sort(key=lambda x: (x.start, x.end))
            run = [clip_spans[0]]
            lo, hi = clip_spans[0].start, clip_spans[0].end
            for span in clip_spans[1:]:
                if span.start <= hi:  # overlapping or touching clips: one stretch
                    hi = max(hi, span.end)
                    run.append(span)
                else:
                    out.append(Fact(s, p, o, lo, hi, tuple(x.clip for x in run)))
                    run, lo, hi = [span], span.start, span.end
            out.append(Fact(s, p, o, lo, hi, tuple(x.clip for x in run)))
        return sorted(out, key=lambda f: (f.start, f.subject, f.predicate, f.object))

    def holds_during(self, a: float, b: float, predicate: str | None = None) -> list[Fact]:
        """Facts that hold throughout [a, b]: their stretch of clips covers all of [a, b]."""
        q = Interval(a, b)
        return [f for f in self.facts(a, b, predicate) if holds_during(f.interval, q)]

    def holds_at(self, t: float, predicate: str | None = None) -> list[Fact]:
        """Facts asserted by a clip whose interval contains t."""
        return self.holds_during(t, t, predicate)

    def events(self, a: float | None = None, b: float | None = None) -> list[EventRecord]:
        """Every event (or those of clips meeting [a, b]) in time order, with roles and caption."""
        window = ""
        if a is not None or b is not None:
            clips = self.index.between(a if a is not None else float("-inf"), b if b is not None else float("inf"))
            if not clips:
                return []
            window = "VALUES ?c { " + " ".join(f"<{c}>" for c in clips) + " }"
        roles = " ".join(f"<{RS}{r}>" for r in ROLES)
        rows = self.store.query(f"""SELECT ?e ?c ?k ?run ?s ?end ?t ?role ?x ?cap ?conf WHERE {{ {window}
          ?c a <{RS}Clip> ; <{RS}clipIndex> ?k ; <{RS}inRun> ?run ; <{RS}startSeconds> ?s ; <{RS}endSeconds> ?end .
          OPTIONAL {{ ?c <{RS}captionText> ?cap }} OPTIONAL {{ ?c <{RS}confidence> ?conf }}
          GRAPH ?c {{ ?e <{RS}observedIn> ?c .
            {{ ?e a ?t }} UNION {{ VALUES ?role {{ {roles} }} ?e ?role ?x }} }}
        }}""").rows
        records: dict[str, EventRecord] = {}
        for e, c, k, run, s, end, t, role, x, cap, conf in rows:
            rec = records.get(str(e))
            if rec is None:
                rec = records[str(e)] = EventRecord(
                    str(e), str(c), int(term_value(k)), str(run), float(str(s)), float(str(end)), [],
                    caption=str(cap) if cap is not None else None,
                    confidence=float(str(conf)) if conf is not None else None,
                )
            if t is not None and str(t) not in rec.types:
                rec.types.append(str(t))
            if role is not None:
                rec.roles[str(role)[len(RS):]] = str(x)
        return sorted(records.values(), key=lambda r: (r.start, r.run, r.index))


def _bnode_components(triples) -> list[frozenset]:
    """Split triples into groups joined by shared blank nodes (ground triples stand alone)."""
    parent: dict = {}

    def find(x):
        parent.setdefault(x, x)
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for s, _, o in triples:
        if isinstance(s, BNode) and isinstance(o, BNode):
            ra, rb = find(s), find(o)
            if ra != rb:
                parent[ra] = rb
    groups: dict = {}
    singles = []
    for t in triples:
        s, _, o = t
        node = s if isinstance(s, BNode) else o if isinstance(o, BNode) else None
        if node is None:
            singles.append(frozenset([t]))
        else:
            groups.setdefault(find(node), []).append(t)
    return singles + [frozenset(g) for g in groups.values()]


def _sense_lines(clip_iri: str, senses) -> str:
    """A clip graph's word senses (rsk.clip.WordSense), without the final ' .': for each word that stands
    for a class, <clip/word/i> with the word, its position, the class and the confidence."""
    lines = []
    for i, sense in enumerate(senses):
        if sense.term is None:
            continue
        w = f"<{clip_iri}/word/{i}>"
        lines += [f"<{clip_iri}> <{RS}hasWordSense> {w}", f"{w} <{RS}senseWord> {nt_string(sense.word)}",
                  f"{w} <{RS}wordPosition> \"{i}\"^^<{XSD}integer>", f"{w} <{RS}denotes> <{sense.term}>",
                  f"{w} <{RS}confidence> {nt_double(min(1.0, max(0.0, float(sense.confidence))))}"]
    return " .\n".join(lines)
