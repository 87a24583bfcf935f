"""The per-run state the temporal rules read, written into every clip: what each manipulator held
when the clip started, and when it last grasped, held and released each thing it handled.

    state = RunState()                              # one per run; clips in index order
    text = state.clip(clip_iri, k, ClipEvent(...))  # N-Triples of clip k's start state, then k applied

With the state in each clip, every commonsense rule over time is a local SHACL constraint on one
clip and its state (shapes/commonsense.ttl), so the streaming check and the whole-graph check are
the same SHACL run on different amounts of data. For clip k of a run:

    <clip/k> rs:startState <clip/k/state> .
    <clip/k/state> rs:grip <clip/k/state/0>, ... .
    <clip/k/state/0> rs:gripAgent <entity/wam> ; rs:gripObject <entity/glass_cup> ;
        rs:lastGraspIndex 3 ; rs:lastHoldIndex 5 ; rs:lastReleaseIndex 1 ; rs:held true .

A grip is written for every (agent, thing) pair of the clip's own event that has a history, and
for everything any manipulator of the run held when the clip started; its indices are the clip indices (before k) of
that agent's last Grasping, Holding and Releasing of that thing in the same run, absent when there
was none. A grasp or hold makes the agent hold the thing; a release (without a grasp or hold in the
same clip) makes it let go. No blank nodes, so replaying a clip body writes nothing twice.

The state is a function of a run's events in clip-index order. The dynamic graph computes it as it
numbers the clips (and replays a run it resumes); `derive_state` computes it from the events of a
store for the runs that lack it (graphs written before the state existed, hand-written ones, runs
whose clips were merged in pieces), which is what `rsk validate` does on load.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterable

from rsk.kb.ontology.terms import RS

_RS = str(RS)
XSD_INTEGER = "http://www.w3.org/2001/XMLSchema#integer"
XSD_BOOLEAN = "http://www.w3.org/2001/XMLSchema#boolean"
RDF_TYPE = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type"
START_STATE, GRIP = str(RS.startState), str(RS.grip)
GRIP_AGENT, GRIP_OBJECT, HELD = str(RS.gripAgent), str(RS.gripObject), str(RS.held)
LAST = {"grasp": str(RS.lastGraspIndex), "hold": str(RS.lastHoldIndex), "release": str(RS.lastReleaseIndex)}
ACTION_CLASSES = {"grasp": str(RS.Grasping), "hold": str(RS.Holding), "release": str(RS.Releasing)}
AGENT = str(RS.hasAgent)
OBJECT_ROLES = tuple(str(r) for r in (RS.hasPatient, RS.hasSource, RS.hasDestination, RS.hasInstrument))
STATE_PREDICATES = (START_STATE, GRIP, GRIP_AGENT, GRIP_OBJECT, HELD, *LAST.values())
# every predicate read_runs and a state's replacement read: what a graph must keep for its state to be derived
READ_PREDICATES = frozenset({str(RS.clipIndex), str(RS.inRun), str(RS.observedIn), RDF_TYPE, AGENT, *OBJECT_ROLES,
                             *STATE_PREDICATES})


@dataclass(frozen=True)
class ClipEvent:
    """What the state needs of one clip's event: its classes, agents, patients and other fillers
    (IRIs as strings). A clip without an event (a caption that did not parse) is `ClipEvent()`."""

    types: frozenset[str] = frozenset()
    agents: tuple[str, ...] = ()
    patients: tuple[str, ...] = ()
    others: tuple[str, ...] = ()  # sources, destinations, instruments

    @classmethod
    def of(cls, types: Iterable, roles: Iterable[tuple[object, object]]) -> "ClipEvent":
        """From the event's types and its (role, filler) pairs (rdflib terms or strings)."""
        agents, patients, others = [], [], []
        for role, filler in roles:
            role, filler = str(role), str(filler)
            bucket = agents if role == AGENT else patients if role == OBJECT_ROLES[0] else \
                others if role in OBJECT_ROLES else None
            if bucket is not None and filler not in bucket:
                bucket.append(filler)
        return cls(frozenset(map(str, types)), tuple(agents), tuple(patients), tuple(others))


@dataclass
class Grip:
    """One agent's history with one thing before a clip."""

    agent: str
    thing: str
    last: dict[str, int] = field(default_factory=dict)  # "grasp" / "hold" / "release" -> clip index
    held: bool = False


class RunState:
    """The state of one run, clip after clip. `kind_of(action IRI)` says which of "grasp", "hold",
    "release" an event class counts as (by default: that class or one under it, per the bundled
    ontology's hierarchy)."""

    def __init__(self, kind_of: Callable[[str], frozenset[str]] | None = None):
        self._pairs: dict[tuple[str, str], Grip] = {}
        self._kinds: dict[str, frozenset[str]] = {}
        self._kind_of = kind_of or _bundled_kinds()
        self.last_index: int | None = None

    def kinds(self, types: Iterable[str]) -> frozenset[str]:
        out: set[str] = set()
        for t in types:
            hit = self._kinds.get(t)
            if hit is None:
                hit = self._kinds[t] = self._kind_of(t)
            out |= hit
        return frozenset(out)

    def grips(self, event: ClipEvent) -> list[Grip]:
        """The grips of a clip's start state for this event, sorted by (agent, thing)."""
        wanted = {(a, x) for a in event.agents for x in (*event.patients, *event.others)}
        found = {pair: self._pairs[pair] for pair in wanted if pair in self._pairs}
        found.update((pair, grip) for pair, grip in self._pairs.items() if grip.held)
        return [found[pair] for pair in sorted(found)]

    def advance(self, k: int, event: ClipEvent) -> None:
        """Apply clip k's event (after its start state was taken)."""
        kinds = self.kinds(event.types)
        takes = "grasp" in kinds or "hold" in kinds
        for agent in event.agents:
            for thing in event.patients:
                grip = self._pairs.get((agent, thing))
                if grip is None and kinds:
                    grip = self._pairs[(agent, thing)] = Grip(agent, thing)
                if grip is None:
                    continue
                for kind in ("grasp", "hold"):
                    if kind in kinds:
                        grip.last[kind] = k
                if takes:
                    grip.held = True
                elif "release" in kinds:  # a clip that grasps and releases keeps its grip
                    grip.last["release"] = k
                    grip.held = False
        self.last_index = k

    def clip(self, clip: str, k: int, event: ClipEvent) -> str:
        """N-Triples of clip k's start state, then clip k applied to the run's state."""
        text = state_ntriples(clip, self.grips(event))
        self.advance(k, event)
        return text


def state_ntriples(clip: str, grips: list[Grip]) -> str:
    """The start-state triples of one clip (see the module docstring), one statement a line."""
    state = f"<{clip}/state>"
    lines = [f"<{clip}> <{START_STATE}> {state} ."]
    for i, grip in enumerate(grips):
        node = f"<{clip}/state/{i}>"
        lines.append(f"{state} <{GRIP}> {node} .")
        lines.append(f"{node} <{GRIP_AGENT}> <{grip.agent}> .")
        lines.append(f"{node} <{GRIP_OBJECT}> <{grip.thing}> .")
        for kind in ("grasp", "hold", "release"):
            if kind in grip.last:
                lines.append(f'{node} <{LAST[kind]}> "{grip.last[kind]}"^^<{XSD_INTEGER}> .')
        if grip.held:
            lines.append(f'{node} <{HELD}> "true"^^<{XSD_BOOLEAN}> .')
    return "\n".join(lines) + "\n"


def _bundled_kinds() -> Callable[[str], frozenset[str]]:
    from rsk.kb.ontology.index import Ontology

    return kinds_from(Ontology.load())


def kinds_from(ontology) -> Callable[[str], frozenset[str]]:
    """`kind_of` for RunState from an Ontology index: a class counts as a grasp when it is
    rs:Grasping or under it (and so on)."""
    def kind_of(action: str) -> frozenset[str]:
        return frozenset(kind for kind, cls in ACTION_CLASSES.items() if ontology.is_a(action, cls))

    return kind_of


# ---------------------------------------------------------------------------------------------
# deriving the state of stored runs


@dataclass
class _Clip:
    iri: str
    run: str
    index: int
    types: set[str] = field(default_factory=set)
    roles: list[tuple[str, str]] = field(default_factory=list)
    has_state: bool = False


def read_runs(pairs: Callable[[str], Iterable[tuple[str, object]]], events: bool = True) -> dict[str, list[_Clip]]:
    """Every run's clips in index order, each with its event's types and roles (with `events`).

    `pairs(predicate IRI)` yields the (subject IRI, object) of every triple with that predicate
    in any graph (an object is an IRI string or a literal's lexical form); reading by predicate
    keeps this linear in the size of the graph.
    """
    clips: dict[str, _Clip] = {}
    index = {s: o for s, o in pairs(str(RS.clipIndex))}
    for s, run in pairs(str(RS.inRun)):
        try:
            clips[s] = _Clip(s, str(run), int(str(index[s])))
        except (KeyError, ValueError):
            continue  # a clip without a usable index has no place in time
    for s, _ in pairs(START_STATE):
        if s in clips:
            clips[s].has_state = True
    event_clip: dict[str, _Clip] = {}
    if not events:
        pairs = lambda predicate: ()  # noqa: E731 - the clips alone
    for e, c in pairs(str(RS.observedIn)):
        clip = clips.get(str(c))
        if clip is not None:
            event_clip[e] = clip
    for role in (AGENT, *OBJECT_ROLES):
        for e, x in pairs(role):
            clip = event_clip.get(e)
            if clip is not None:
                clip.roles.append((role, str(x)))
    for e, t in pairs(RDF_TYPE):
        clip = event_clip.get(e)
        if clip is not None:
            clip.types.add(str(t))
    runs: dict[str, list[_Clip]] = {}
    for clip in clips.values():
        runs.setdefault(clip.run, []).append(clip)
    for run in runs.values():
        run.sort(key=lambda c: (c.index, c.iri))
    return runs


def store_pairs(store) -> Callable[[str], Iterable[tuple[str, str]]]:
    """`pairs` for read_runs over an rsk store (any backend): one SELECT per predicate."""
    def pairs(predicate: str):
        rows = store.query(f"SELECT ?s ?o WHERE {{ {{ ?s <{predicate}> ?o }} UNION "
                           f"{{ GRAPH ?g {{ ?s <{predicate}> ?o }} }} }}").rows
        for s, o in rows:
            yield str(s), str(o)

    return pairs


def derive_state(runs: dict[str, list[_Clip]], only_missing: bool = True,
                 kind_of: Callable[[str], frozenset[str]] | None = None) -> tuple[str, set[str]]:
    """(N-Triples of the start state of every clip, the runs it covers): of the runs where some
    clip has none (`only_missing`), or of every run. Clips sharing an index (a run merged from
    overlapping pieces) are applied in IRI order."""
    kind_of = kind_of or _bundled_kinds()
    parts: list[str] = []
    covered: set[str] = set()
    for run, clips in sorted(runs.items()):
        if only_missing and all(c.has_state for c in clips):
            continue
        covered.add(run)
        state = RunState(kind_of)
        for clip in clips:
            parts.append(state.clip(clip.iri, clip.index, ClipEvent.of(clip.types, clip.roles)))
    return "".join(parts), covered


def replay(runs: dict[str, list[_Clip]], run: str, kind_of=None) -> RunState:
    """The state of `run` after its stored clips (a dynamic graph resuming the run)."""
    state = RunState(kind_of)
    for clip in runs.get(run, ()):
        state.advance(clip.index, ClipEvent.of(clip.types, clip.roles))
    return state
