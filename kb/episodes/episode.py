"""Episodes of a dynamic graph: its clips smoothed into steps, steps grouped into tasks, what comes next.

    episodes = build_episodes(open_store("run.trig", read_only=True))   # one Episode per run
    text = narrative(episodes); body = episodes_trig(episodes)   # for people; for the store

Per run with base B, written beside the clips (which stay as they are):
- step n: default-graph metadata `<B>step/n a rs:Step` (rs:stepIndex, rs:startSeconds/endSeconds, an
  OWL-Time interval on the run's clock, rs:captionText = the step's sentence, rs:confidence,
  prov:wasDerivedFrom each of its clips) and a named graph `<B>step/n` with what the step asserts:
  the event `<B>step/n/event` (action class, roles, rs:inStep the step, rs:directlyFollowedBy the next
  step's event), the binary edges and entity types, exactly as a clip graph has them;
- task m: `<B>task/m` typed by the ontology's task classes, with rs:hasStep, its agent, source,
  destination and substance, and its interval;
- `rs:expectedNext` on every clip (from the clips up to it only: what a robot knew then) and every step,
  an rs:Expectation with rs:expectedCommand, rs:expectedAction, rs:expectedAgent/Object, rs:confidence.
`layer(store, "steps")` presents the steps as a dynamic graph of their own, so the same SHACL shapes and
engines check either layer.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Sequence

import pyoxigraph as ox

from rsk.errors import GraphLoadError, UsageError
from rsk.kb.episodes.decoder import (
    Expected,
    Observation,
    Step,
    StepKey,
    _anticipation_for,
    decode,
    expect_next,
    filtered,
    next_steps,
    observation,
    raw_steps,
)
from rsk.kb.episodes.grammar import TaskGrammar, TaskType
from rsk.kb.rdf import RS_NS, local_name, term_value

RS = RS_NS
PROV = "http://www.w3.org/ns/prov#"
TIME = "http://www.w3.org/2006/time#"
RDF_TYPE = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type"
RDFS_LABEL = "http://www.w3.org/2000/01/rdf-schema#label"
XSD = "http://www.w3.org/2001/XMLSchema#"
_EVENT = "urn:rsk:placeholder:event"
LOOKBACK = 40  # clips the causal tracker re-decodes for each clip's expectation
HISTORY = 24  # steps before a step that its expectation looks back on (a pointed object, a destination)


@dataclass
class Task:
    """Consecutive steps of one agent towards one goal, typed by the ontology."""

    type: TaskType | None
    steps: list[int]  # indices into Episode.steps
    agent: str | None
    start: float
    end: float
    patient: str | None = None  # a pour's substance, a pointing's target
    source: str | None = None
    destination: str | None = None

    @property
    def name(self) -> str:
        return self.type.label if self.type is not None else "activity"


@dataclass
class Episode:
    """One run: its observations, steps, tasks and expectations."""

    run: str
    base: str
    observations: list[Observation]
    steps: list[Step]
    tasks: list[Task] = field(default_factory=list)
    expected: list[Expected | None] = field(default_factory=list)  # per step
    clip_expected: list[Expected | None] = field(default_factory=list)  # per clip
    fps: float | None = None


# --- reading clips ------------------------------------------------------------------------------------

CLIPS_QUERY = f"""SELECT ?run ?c ?k ?s ?e ?cap ?conf ?probs ?ant WHERE {{
  ?c a <{RS}Clip> ; <{RS}inRun> ?run ; <{RS}clipIndex> ?k ; <{RS}startSeconds> ?s ; <{RS}endSeconds> ?e .
  OPTIONAL {{ ?c <{RS}captionText> ?cap }} OPTIONAL {{ ?c <{RS}confidence> ?conf }}
  OPTIONAL {{ ?c <{RS}tokenProbabilities> ?probs }} OPTIONAL {{ ?c <{RS}anticipation> ?ant }}
}}"""


def observations(store) -> dict[str, list[Observation]]:
    """Every run's clips as time-ordered observations (caption words with their probabilities)."""
    from rsk.kb.ontology.linking import Linker

    linker = Linker.default()
    parsed: dict[str | None, Observation] = {}
    runs: dict[str, list[tuple]] = {}
    for run, c, k, s, e, cap, conf, probs, ant in store.query(CLIPS_QUERY).rows:
        runs.setdefault(str(run), []).append((*_clip_row(c, k, s, e, cap, conf, probs), ant))
    if any(r[4] is None for rows in runs.values() for r in rows):
        told = _event_sentences(store)
        runs = {run: [r if r[4] is not None else (*r[:4], told.get(r[3]), *r[5:]) for r in rows]
                for run, rows in runs.items()}
    out = {}
    for run, rows in runs.items():
        rows.sort(key=lambda r: (r[2], r[0]))
        obs = []
        for k, s, e, clip, cap, conf, probs, ant in rows:
            template = parsed.get(cap)  # parsed once per sentence; the probabilities are the clip's own
            if template is None:
                template = parsed[cap] = observation(cap, 0.0, 0.0, None, conf, linker=linker)
            if template.key is None:
                obs.append(Observation(s, e, None, {}, 1.0 if conf is None else conf, clip, cap))
                continue
            obs.append(observation(cap, s, e, _probabilities(probs), conf, clip, linker=linker, key=template.key,
                                   anticipation=_anticipation(ant)))
        out[run] = obs
    return out


def _clip_row(c, k, s, e, cap, conf, probs) -> tuple:
    """One clip's values, checked: a graph from elsewhere may hold anything, and a clip index that is
    no whole number or a time that is not finite is one error naming the clip, not a traceback."""
    import math

    def number(term, what: str) -> float:
        try:
            value = float(str(term))
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise GraphLoadError(f"{c}: {what} {str(term)!r} is not a finite number; fix the clip "
                                 "(`rsk validate SOURCE --layer clips` lists such faults)")
        return value

    index = term_value(k)
    if not isinstance(index, int) or isinstance(index, bool):
        raise GraphLoadError(f"{c}: rs:clipIndex {str(k)!r} is not a whole number; fix the clip "
                             "(`rsk validate SOURCE --layer clips` lists such faults)")
    return (index, number(s, "rs:startSeconds"), number(e, "rs:endSeconds"), str(c),
            str(cap) if cap is not None else None,
            number(conf, "rs:confidence") if conf is not None else None,
            str(probs) if probs is not None else None)


def _probabilities(text: str | None):
    """A clip's rs:tokenProbabilities (JSON), or None when absent or not JSON: the words then count
    as said with the clip's confidence."""
    if not text:
        return None
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return None
    import math

    ok = isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                         and math.isfinite(v) and 0 <= v <= 1 for v in value)
    return value if ok else None


def _anticipation(term) -> list:
    """A clip's rs:anticipation (a JSON list of [action, word, probability]), or [] when absent or not
    that: a graph from elsewhere may hold anything, and a bad entry only loses the anticipation."""
    if term is None:
        return []
    try:
        value = json.loads(str(term))
    except (ValueError, RecursionError):
        return []
    return [v for v in value if isinstance(v, list) and len(v) == 3] if isinstance(value, list) else []


def _event_sentences(store) -> dict[str, str]:
    """For clips without caption text: the sentence their event states (type and roles, `with` edges)."""
    from rsk.kb.ontology.command import ACTIONS

    word_of = {str(klass): word for word, (klass, _) in ACTIONS.items()}
    roles = " ".join(f"<{RS}{r}>" for r in ("hasAgent", "hasPatient", "hasSource", "hasDestination"))
    rows = store.query(f"""SELECT ?c ?t ?role ?x ?y WHERE {{
      ?c a <{RS}Clip> FILTER NOT EXISTS {{ ?c <{RS}captionText> ?cap }}
      GRAPH ?c {{ ?e <{RS}observedIn> ?c .
        {{ ?e a ?t }} UNION {{ VALUES ?role {{ {roles} }} ?e ?role ?x OPTIONAL {{ ?x <{RS}contains> ?y }} }} }}
    }}""").rows
    events: dict[str, dict] = {}
    for c, t, role, x, y in rows:
        ev = events.setdefault(str(c), {"word": None})
        if t is not None and str(t) in word_of:
            ev["word"] = word_of[str(t)]
        if role is not None:
            ev[local_name(role)] = str(x).rsplit("/", 1)[-1]
            if y is not None:
                ev["with"] = str(y).rsplit("/", 1)[-1]
    out = {}
    for clip, ev in events.items():
        word, agent = ev["word"], ev.get("hasAgent")
        if word is None:
            continue
        if word == "none" or agent is None:
            out[clip] = "none"
        elif word == "empty_move":
            out[clip] = f"{agent} empty_move"
        elif word == "pour":
            text = f"{agent} pour {ev.get('hasPatient', 'something')}"
            text += f" from {ev['hasSource']}" if "hasSource" in ev else ""
            out[clip] = text + (f" to {ev['hasDestination']}" if "hasDestination" in ev else "")
        elif "hasPatient" in ev:
            out[clip] = f"{agent} {word} {ev['hasPatient']}" + (f" with {ev['with']}" if "with" in ev else "")
    return out


def run_fps(store, run: str) -> float | None:
    """The run's frame rate (rs:fps), else what a clip's end frame and end time imply."""
    rows = store.query(f"SELECT ?f WHERE {{ <{run}> <{RS}fps> ?f }}").rows
    if rows:
        return float(str(rows[0][0]))
    rows = store.query(f"""SELECT ?ef ?e WHERE {{ ?c <{RS}inRun> <{run}> ; <{RS}endFrame> ?ef ; <{RS}endSeconds> ?e
      FILTER(?e > 0) }} LIMIT 1""").rows
    return float(str(rows[0][0])) / float(str(rows[0][1])) if rows else None


# --- building -----------------------------------------------------------------------------------------


def build_episode(run: str, obs: Sequence[Observation], grammar: TaskGrammar, smooth: bool = True,
                  fps: float | None = None, causal: bool = True, workcell: Sequence[str] | None = None) -> Episode:
    """Steps, tasks and expectations of one run's observations; `workcell`: the agents known to work there
    (decoder.next_steps)."""
    base = run[: -len("run")] if run.endswith("run") else run
    obs = list(obs)
    steps = decode(obs, grammar) if smooth else raw_steps(obs)
    episode = Episode(run, base, obs, steps, fps=fps)
    episode.tasks = group_tasks(steps, grammar)
    agents = list(dict.fromkeys(s.key.agent for s in steps if s.key.agent))
    episode.expected = [expect_next(steps[max(0, i + 1 - HISTORY): i + 1], grammar, agents, workcell)
                        for i in range(len(steps))]
    episode.clip_expected = clip_expectations(obs, grammar, workcell) if causal else []
    return episode


def build_episodes(store, grammar: TaskGrammar | None = None, smooth: bool = True,
                   causal: bool = True, workcell: Sequence[str] | None = None) -> list[Episode]:
    """An Episode per run of the store (or saved file, or endpoint), in run order."""
    grammar = grammar or TaskGrammar.load()
    runs = observations(store)
    if not runs:
        raise UsageError("the source holds no clips (rs:Clip with rs:inRun); caption a video first")
    return [build_episode(run, obs, grammar, smooth, run_fps(store, run), causal, workcell)
            for run, obs in sorted(runs.items())]


class Tracker:
    """Online: what the clips so far say is happening, and what is expected next (one call per clip).

    The current step is not the last hard step of a decoding but the filtered posterior over step states
    (`decoder.filtered`: every way the clips so far could have gone, weighed); the expectation is the
    next step of each possible current step, weighed by how probable that current step is.
    """

    def __init__(self, grammar: TaskGrammar | None = None, lookback: int = LOOKBACK,
                 workcell: Sequence[str] | None = None):
        self.grammar = grammar or TaskGrammar.load()
        self.lookback = lookback
        self.workcell = tuple(workcell or ())  # the agents known to work there (decoder.next_steps)
        self.observations: list[Observation] = []

    def add(self, obs: Observation) -> Expected | None:
        self.observations.append(obs)
        window = self.observations[-self.lookback:]
        steps = decode(window, self.grammar)
        return expect_after(steps, filtered(window, self.grammar), self.grammar, current=obs, workcell=self.workcell)


def expect_after(steps: Sequence[Step], posterior, grammar: TaskGrammar, floor: float = 1e-3,
                 current: Observation | None = None, workcell: Sequence[str] | None = None) -> Expected | None:
    """The most probable next step when the current one is uncertain: sum over the current step's posterior
    (key, poured, probability) of P(next | that step, the steps before it). `current`: the latest clip,
    whose anticipation (what its agent reaches for) names the object of a step the history cannot."""
    if not posterior:
        return expect_next(steps, grammar, workcell=workcell)
    scores: dict[StepKey, float] = {}
    before = list(steps[:-1]) if steps else []
    for key, poured, p in posterior:
        if p < floor:
            break
        if steps and steps[-1].key == key:
            history = [*before, replace(steps[-1], poured=poured)]
        else:
            history = [*steps, Step(key, 0, 0, 0.0, 0.0, p, poured,
                                    anticipation=_anticipation_for(key, current) if current is not None else {})]
        for nxt, q in next_steps(history, grammar, workcell=workcell).items():
            if nxt != key:
                scores[nxt] = scores.get(nxt, 0.0) + p * q
    if not scores:
        return expect_next(steps, grammar, workcell=workcell)
    key, q = max(scores.items(), key=lambda kv: kv[1])
    return Expected(key, round(q, 4))


def clip_expectations(obs: Sequence[Observation], grammar: TaskGrammar,
                      workcell: Sequence[str] | None = None) -> list[Expected | None]:
    """For each clip, the expected next step from the clips up to it only."""
    tracker = Tracker(grammar, workcell=workcell)
    return [tracker.add(o) for o in obs]


def group_tasks(steps: Sequence[Step], grammar: TaskGrammar) -> list[Task]:
    """Tasks: for each agent, the steps from its hand leaving a free state to its next release, with
    the empty move before (the reach) and after (the withdraw); a pointing between free moves is one too."""
    tasks: list[Task] = []
    i = 0
    n = len(steps)
    while i < n:
        agent = steps[i].key.agent
        j = i
        # a reach: empty moves of this agent before the first real step
        while j < n and steps[j].key.agent == agent and steps[j].key.action in ("empty_move", "none"):
            j += 1
        if j >= n or steps[j].key.agent != agent:
            if tasks and tasks[-1].agent == agent and tasks[-1].steps[-1] == i - 1:  # a withdraw
                tasks[-1].steps.extend(range(i, j))
                tasks[-1].end = steps[j - 1].end
            i = j
            continue
        members = list(range(i, j))
        k = j
        if steps[k].key.action in ("point", "intend"):
            while k < n and steps[k].key.agent == agent and steps[k].key.action in ("point", "intend"):
                members.append(k)
                k += 1
        else:
            while k < n and steps[k].key.agent == agent and steps[k].key.action not in ("empty_move", "point", "intend"):
                members.append(k)
                k += 1
                if steps[k - 1].key.action == "release":
                    break
        # the withdraw, unless it is the reach of this agent's next task
        w = k
        while w < n and steps[w].key.agent == agent and steps[w].key.action in ("empty_move", "none"):
            w += 1
        reach_next = w < n and steps[w].key.agent == agent and steps[w].key.action not in ("empty_move", "none")
        if not reach_next:
            members.extend(range(k, w))
            k = w
        tasks.append(_task(steps, members, grammar))
        i = k
    return tasks


def _task(steps: Sequence[Step], members: list[int], grammar: TaskGrammar) -> Task:
    keys = [steps[m].key for m in members]
    ttype = grammar.task_type({k.action for k in keys})
    task = Task(ttype, members, keys[0].agent, steps[members[0]].start, steps[members[-1]].end)
    pour = next((k for k in keys if k.action == "pour"), None)
    if pour is not None:
        task.patient, task.source, task.destination = pour.substance, pour.obj, pour.destination
    else:
        held = next((k for k in keys if k.action in ("grasp", "hold", "move", "release") and k.obj), None)
        point = next((k for k in keys if k.action in ("point", "intend") and k.obj), None)
        task.patient = (held or point).obj if (held or point) else None
    return task


# --- for people ----------------------------------------------------------------------------------------


def narrative(episodes: Sequence[Episode]) -> str:
    """Tasks, their steps with times, and what is expected next, one line each."""
    lines = []
    for ep in episodes:
        lines.append(f"run {ep.run}: {len(ep.observations)} clips, {len(ep.steps)} steps, {len(ep.tasks)} tasks")
        starts = {t.steps[0]: (i, t) for i, t in enumerate(ep.tasks)}
        in_task = {m for t in ep.tasks for m in t.steps}
        for m, s in enumerate(ep.steps):
            if m in starts:
                t_i, task = starts[m]
                lines.append(f"  task {t_i}  {task.start:6.1f}–{task.end:5.1f} s  {task.name}: {_task_phrase(task)}")
            indent = "    " if m in in_task else "  "
            lines.append(f"{indent}step {m:<3} {s.start:6.1f}–{s.end:5.1f} s  {s.key.sentence}"
                         f"  ({s.clips} clip{'s' if s.clips != 1 else ''}, confidence {s.confidence:.2f})")
        if ep.expected and ep.expected[-1] is not None:
            e = ep.expected[-1]
            lines.append(f"  next: {_key_phrase(e.key)} (p = {e.probability:.2f})")
    return "\n".join(lines) + "\n"


def _key_phrase(key: StepKey) -> str:
    text = key.sentence
    return text.replace("None ", "someone ").replace(" something", " an object" if key.action != "pour" else " something")


def _task_phrase(task: Task) -> str:
    agent = task.agent or "someone"
    if task.type is not None and task.type.iri.endswith("PouringTask"):
        return f"{agent} pours {task.patient} from {task.source} into {task.destination}"
    if task.type is not None and task.type.iri.endswith("PointingTask"):
        return f"{agent} points at {task.patient}"
    if task.patient:
        return f"{agent} handles {task.patient}"
    return f"{agent} moves"


def key_json(k: StepKey) -> dict:
    """A step's words as JSON: its sentence, agent, action, object, substance and destination."""
    return {"sentence": k.sentence, "agent": k.agent, "action": k.action, "object": k.obj,
            "substance": k.substance, "destination": k.destination}


def expected_json(e: Expected | None) -> dict | None:
    """An expectation as JSON: the expected step's words and its probability."""
    return None if e is None else {**key_json(e.key), "probability": e.probability}


def episodes_json(episodes: Sequence[Episode]) -> dict:
    exp_json = expected_json

    out = []
    for ep in episodes:
        out.append({
            "run": ep.run,
            "clips": len(ep.observations),
            "steps": [{"index": i, "iri": f"{ep.base}step/{i}", "start": round(s.start, 3), "end": round(s.end, 3),
                       **key_json(s.key), "confidence": round(s.confidence, 4), "clips": list(s.refs),
                       "expected_next": exp_json(ep.expected[i] if i < len(ep.expected) else None)}
                      for i, s in enumerate(ep.steps)],
            "tasks": [{"index": i, "iri": f"{ep.base}task/{i}", "type": t.type.iri if t.type else None,
                       "label": t.name, "agent": t.agent, "substance": t.patient if t.source else None,
                       "target": t.patient if not t.source else None, "source": t.source,
                       "destination": t.destination, "start": round(t.start, 3), "end": round(t.end, 3),
                       "steps": t.steps}
                      for i, t in enumerate(ep.tasks)],
        })
    return {"episodes": out}


# --- RDF ---------------------------------------------------------------------------------------------


def _lit(x: float) -> str:
    return f'"{float(x)!r}"^^<{XSD}double>'


def _str(text: str) -> str:
    return json.dumps(text)


def expectation_lines(subject: str, node: str, e: Expected, base: str, grammar: TaskGrammar) -> list[str]:
    """N-Triples lines (without the final dot) of `subject rs:expectedNext node`, the rs:Expectation `e`."""
    lines = [f"<{subject}> <{RS}expectedNext> <{node}>", f"<{node}> <{RDF_TYPE}> <{RS}Expectation>",
             f"<{node}> <{RS}expectedCommand> {_str(_key_phrase(e.key))}",
             f"<{node}> <{RS}confidence> {_lit(e.probability)}"]
    klass = grammar.classes.get(e.key.action)
    if klass:
        lines.append(f"<{node}> <{RS}expectedAction> <{klass}>")
    if e.key.agent:
        lines.append(f"<{node}> <{RS}expectedAgent> <{base}entity/{e.key.agent}>")
    if e.key.obj:
        lines.append(f"<{node}> <{RS}expectedObject> <{base}entity/{e.key.obj}>")
    return lines


def episodes_trig(episodes: Sequence[Episode], grammar: TaskGrammar | None = None) -> str:
    """The steps, tasks and expectations of `episodes` as one TriG body (to write beside the clips)."""
    from rdflib import URIRef

    from rsk.kb.ontology.command import command_graph, parse
    from rsk.kb.rdf import nt_term

    grammar = grammar or TaskGrammar.load()
    parts: list[str] = []
    graphs: dict[str, list[str]] = {}
    said: dict[tuple[str, str], list[str]] = {}
    for ep in episodes:
        base = ep.base
        clock = f"<{base}clock>"
        activity = f"{base}episodes"
        default = [f"<{activity}> <{RDF_TYPE}> <{PROV}Activity>", f"<{activity}> <{PROV}used> <{ep.run}>",
                   f"<{activity}> <{RDFS_LABEL}> {_str('smoothing of the clips into steps and tasks (rsk episodes)')}"]
        for i, s in enumerate(ep.steps):
            step = f"{base}step/{i}"
            event = f"{step}/event"
            default += [
                f"<{step}> <{RDF_TYPE}> <{RS}Step>", f"<{step}> <{RS}stepIndex> {i}",
                f"<{step}> <{RS}inRun> <{ep.run}>", f"<{step}> <{PROV}wasGeneratedBy> <{activity}>",
                f"<{step}> <{RS}startSeconds> {_lit(s.start)}", f"<{step}> <{RS}endSeconds> {_lit(s.end)}",
                f"<{step}> <{RS}captionText> {_str(s.key.sentence)}",
                f"<{step}> <{RS}confidence> {_lit(min(1.0, max(0.0, s.confidence)))}",
                f"<{step}> <{TIME}hasBeginning> <{step}/begin>", f"<{step}> <{TIME}hasEnd> <{step}/end>",
                f"<{step}/begin> <{TIME}inTimePosition> <{step}/begin/position>",
                f"<{step}/begin/position> <{TIME}numericPosition> {_lit(s.start)}",
                f"<{step}/begin/position> <{TIME}hasTRS> {clock}",
                f"<{step}/end> <{TIME}inTimePosition> <{step}/end/position>",
                f"<{step}/end/position> <{TIME}numericPosition> {_lit(s.end)}",
                f"<{step}/end/position> <{TIME}hasTRS> {clock}",
            ]
            if ep.fps:
                default += [f"<{step}> <{RS}startFrame> {max(0, round(s.start * ep.fps))}",
                            f"<{step}> <{RS}endFrame> {max(0, round(s.end * ep.fps) - 1, round(s.start * ep.fps))}"]
            default += [f"<{step}> <{PROV}wasDerivedFrom> <{ref}>" for ref in dict.fromkeys(s.refs) if ref]
            e = ep.expected[i] if i < len(ep.expected) else None
            if e is not None:
                default += expectation_lines(step, f"{step}/next", e, base, grammar)
            template = said.get((s.key.sentence, base))
            if template is None:  # a day has thousands of steps and a few dozen sentences
                try:
                    cmd = parse(s.key.sentence)
                except Exception:  # a key that is no sentence (an unknown agent): the step keeps its text only
                    cmd = None
                template = []
                if cmd is not None:
                    g = command_graph(cmd, base, event=URIRef(_EVENT))
                    template = [f"{nt_term(a)} {nt_term(b)} {nt_term(c)}" for a, b, c in g]
                said[(s.key.sentence, base)] = template
            body = [line.replace(f"<{_EVENT}>", f"<{event}>") for line in template]
            body.append(f"<{event}> <{RS}inStep> <{step}>")
            if i + 1 < len(ep.steps):
                body.append(f"<{event}> <{RS}directlyFollowedBy> <{base}step/{i + 1}/event>")
            graphs[step] = body
        for m, task in enumerate(ep.tasks):
            t = f"{base}task/{m}"
            klass = task.type.iri if task.type is not None else RS + "Task"
            default += [f"<{t}> <{RDF_TYPE}> <{klass}>", f"<{t}> <{RS}inRun> <{ep.run}>",
                        f"<{t}> <{RDFS_LABEL}> {_str(f'{task.name} {m}: {_task_phrase(task)}')}",
                        f"<{t}> <{RS}startSeconds> {_lit(task.start)}", f"<{t}> <{RS}endSeconds> {_lit(task.end)}"]
            default += [f"<{t}> <{RS}hasStep> <{base}step/{i}/event>" for i in task.steps]
            if task.agent:
                default.append(f"<{t}> <{RS}hasAgent> <{base}entity/{task.agent}>")
            for role, value in (("hasPatient", task.patient), ("hasSource", task.source),
                                ("hasDestination", task.destination)):
                if value:
                    default.append(f"<{t}> <{RS}{role}> <{base}entity/{value}>")
        for k, (o, e) in enumerate(zip(ep.observations, ep.clip_expected)):
            if e is not None and o.ref:
                default += expectation_lines(o.ref, f"{o.ref}/next", e, base, grammar)
        parts.append("".join(line + " .\n" for line in default))
    for g, body in graphs.items():
        parts.append(f"GRAPH <{g}> {{\n" + "".join(line + " .\n" for line in body) + "}\n")
    return "".join(parts)


def write_episodes(store, episodes: Sequence[Episode], grammar: TaskGrammar | None = None) -> None:
    """Write steps, tasks and expectations into the store (one request), beside its clips."""
    store.write(episodes_trig(episodes, grammar))
    _forget_indexes(store)


def _forget_indexes(store) -> None:
    """The step index `ask` keeps for a store object describes the steps it had (it is rebuilt)."""
    from rsk.kb.episodes.question import forget_step_index

    forget_step_index(store)


def has_steps(store) -> bool:
    return bool(store.query(f"SELECT ?s WHERE {{ ?s a <{RS}Step> }} LIMIT 1").rows)


def drop_episodes(store) -> None:
    """Remove a previous smoothing (steps, tasks, expectations) so it can be written anew."""
    store.update(f"""DELETE {{ GRAPH ?s {{ ?a ?b ?c }} }} WHERE {{ ?s a <{RS}Step> GRAPH ?s {{ ?a ?b ?c }} }} ;
DELETE {{ ?x ?p ?o }} WHERE {{ ?s a <{RS}Step> . ?x ?p ?o FILTER(STRSTARTS(STR(?x), STR(?s))) }} ;
DELETE {{ ?t ?p ?o }} WHERE {{ ?t <{RS}hasStep> ?e ; ?p ?o }} ;
DELETE {{ ?c <{RS}expectedNext> ?n . ?n ?p ?o }} WHERE {{ ?c <{RS}expectedNext> ?n . ?n ?p ?o }}""")
    _forget_indexes(store)


# --- layers for SHACL ----------------------------------------------------------------------------------


def layer(store, which: str) -> ox.Store:
    """One layer of a graph with clips and steps, as a dynamic graph the SHACL shapes check.

    "clips": everything but the steps, tasks and expectations. "steps": each step presented as a clip
    (rs:Clip, rs:clipIndex = its index, its event rs:observedIn it), with the run and its G_e; no clips.
    """
    if which not in ("clips", "steps"):
        raise UsageError(f"--layer {which!r}: use clips or steps")
    quads = list(ox.parse(store.dump(), ox.RdfFormat.N_QUADS, lenient=True))  # pyoxigraph quads, the engines' terms
    steps = {q.subject.value for q in quads if q.predicate.value == RDF_TYPE and q.object.value == RS + "Step"
             and isinstance(q.graph_name, ox.DefaultGraph)}
    derived = {q.subject.value for q in quads if q.predicate.value == RS + "hasStep"}
    clips = {q.subject.value for q in quads if q.predicate.value == RDF_TYPE and q.object.value == RS + "Clip"}
    out = ox.Store()

    def in_layer(iri: str, members: set[str]) -> bool:
        if iri in members:
            return True
        cut = iri.rfind("/")
        while cut > 0:
            if iri[:cut] in members:
                return True
            cut = iri.rfind("/", 0, cut)
        return False

    def node(x):
        return x

    result = []
    if which == "clips":
        for q in quads:
            g = q.graph_name
            if not isinstance(g, ox.DefaultGraph) and g.value in steps:
                continue
            s = q.subject.value if isinstance(q.subject, ox.NamedNode) else ""
            if in_layer(s, steps) or s in derived or q.predicate.value == RS + "expectedNext":
                continue
            if s.endswith("/next") and in_layer(s, clips):
                continue
            result.append(q)
    else:
        index_p, clip_p, observed = ox.NamedNode(RS + "stepIndex"), ox.NamedNode(RS + "clipIndex"), ox.NamedNode(RS + "observedIn")
        step_t, clip_t = ox.NamedNode(RS + "Step"), ox.NamedNode(RS + "Clip")
        in_step = RS + "inStep"
        for q in quads:
            g = q.graph_name
            s = q.subject.value if isinstance(q.subject, ox.NamedNode) else ""
            if not isinstance(g, ox.DefaultGraph) and g.value in clips:
                continue
            if in_layer(s, clips) or q.predicate.value == RS + "expectedNext" or s in derived:
                continue
            if s.endswith("/next") and in_layer(s, steps):
                continue
            if q.predicate.value == RS + "directlyFollowedBy":
                continue
            p, o = q.predicate, q.object
            if p == index_p:
                p = clip_p
            elif p.value == RDF_TYPE and o == step_t:
                o = clip_t
            elif p.value == in_step:
                p = observed
            elif p.value == PROV + "wasDerivedFrom":
                continue
            result.append(ox.Quad(q.subject, p, o, g))
    out.extend(result)
    return out


# --- sources --------------------------------------------------------------------------------------------


@dataclass
class EpisodesRun:
    """What `rsk episodes` computed: the episodes and a store holding the clips and the episode layer."""

    episodes: list[Episode]
    store: object  # an in-memory Store (a copy of the source plus the steps), or the source itself
    written: bool = False


def with_episodes(source, grammar: TaskGrammar | None = None, smooth: bool = True, write: bool = False,
                  causal: bool = True, workcell: Sequence[str] | None = None) -> EpisodesRun:
    """Episodes of SOURCE (a saved file, a store folder or an endpoint), with the step layer beside its clips.

    `write=True` writes the steps into SOURCE itself (a store folder or an endpoint, opened read-write),
    replacing an earlier smoothing; otherwise the source is copied into memory and left untouched.
    """
    from pathlib import Path

    from rsk.kb.graph.store import is_url, open_store

    grammar = grammar or TaskGrammar.load()
    if write:
        spec = str(source)
        if not is_url(spec) and not Path(spec).is_dir():
            raise UsageError(f"{source}: --write needs a store folder or an endpoint URL; a saved file is never "
                             "rewritten (use --emit trig -o FILE)")
        open_store(spec, read_only=True).close()  # the same checks and messages as a read
        store = open_store(spec, durability="transaction")
        if has_steps(store):
            drop_episodes(store)
        episodes = build_episodes(store, grammar, smooth, causal, workcell)
        write_episodes(store, episodes, grammar)
        return EpisodesRun(episodes, store, True)
    src = open_store(source, read_only=True)
    mem = open_store(None)
    mem.load(src.dump(), "nquads")
    if src is not source:
        src.close()
    if has_steps(mem):
        drop_episodes(mem)
    episodes = build_episodes(mem, grammar, smooth, causal, workcell)
    write_episodes(mem, episodes, grammar)
    return EpisodesRun(episodes, mem, False)


@dataclass
class StepRecord:
    """A step as a store holds it (what a viewer or a report shows)."""

    iri: str
    run: str
    index: int
    start: float
    end: float
    sentence: str
    action: str | None  # the class of its event
    confidence: float | None
    clips: list[str]  # prov:wasDerivedFrom


@dataclass
class TaskRecord:
    """A task as a store holds it: its class, label, interval, steps and roles (entity IRIs)."""

    iri: str
    run: str
    klass: str
    label: str
    start: float
    end: float
    steps: list[str]  # step IRIs, in time order
    roles: dict[str, str]  # hasAgent, hasPatient, hasSource, hasDestination -> entity IRI


def read_steps(store) -> tuple[list[StepRecord], list[TaskRecord]]:
    """The step layer of a store (written by `rsk episodes --write` or `episodes_trig`), time-ordered."""
    steps: dict[str, StepRecord] = {}
    for step, run, i, a, b, text, conf, act, clip in store.query(f"""SELECT ?step ?run ?i ?a ?b ?text ?conf ?act ?clip
      WHERE {{ ?step a <{RS}Step> ; <{RS}inRun> ?run ; <{RS}stepIndex> ?i ; <{RS}startSeconds> ?a ; <{RS}endSeconds> ?b .
        OPTIONAL {{ ?step <{RS}captionText> ?text }} OPTIONAL {{ ?step <{RS}confidence> ?conf }}
        OPTIONAL {{ GRAPH ?step {{ ?ev <{RS}inStep> ?step ; a ?act }} }}
        OPTIONAL {{ ?step <{PROV}wasDerivedFrom> ?clip }} }}""").rows:
        rec = steps.get(str(step))
        if rec is None:
            rec = steps[str(step)] = StepRecord(str(step), str(run), int(str(i)), float(str(a)), float(str(b)),
                                                str(text) if text is not None else "", None,
                                                float(str(conf)) if conf is not None else None, [])
        if act is not None and (rec.action is None or str(act).startswith(RS)):
            rec.action = str(act)
        if clip is not None and str(clip) not in rec.clips:
            rec.clips.append(str(clip))
    event_step = {f"{iri}/event": iri for iri in steps}
    tasks: dict[str, TaskRecord] = {}
    for task, run, klass, label, a, b, ev, role, x in store.query(f"""SELECT ?t ?run ?k ?label ?a ?b ?ev ?role ?x
      WHERE {{ ?t <{RS}hasStep> ?ev ; a ?k ; <{RS}inRun> ?run ; <{RS}startSeconds> ?a ; <{RS}endSeconds> ?b .
        OPTIONAL {{ ?t <{RDFS_LABEL}> ?label }}
        OPTIONAL {{ ?t ?role ?x VALUES ?role {{ <{RS}hasAgent> <{RS}hasPatient> <{RS}hasSource> <{RS}hasDestination> }} }} }}""").rows:
        rec = tasks.get(str(task))
        if rec is None:
            rec = tasks[str(task)] = TaskRecord(str(task), str(run), str(klass), str(label) if label else "",
                                                float(str(a)), float(str(b)), [], {})
        if str(klass) != RS + "Task":  # the most specific class the task was typed with
            rec.klass = str(klass)
        step = event_step.get(str(ev))
        if step is not None and step not in rec.steps:
            rec.steps.append(step)
        if role is not None:
            rec.roles[local_name(role)] = str(x)
    for rec in tasks.values():
        rec.steps.sort(key=lambda s: steps[s].index)
    order = lambda r: (r.start, r.end, r.iri)  # noqa: E731
    return sorted(steps.values(), key=order), sorted(tasks.values(), key=order)


def steps_of(store) -> tuple[list[StepRecord], list[TaskRecord], bool]:
    """The step layer of a store, derived in memory (smoothing its clips) when it has none; the flag says
    whether it was derived. The store is never written."""
    if has_steps(store):
        return (*read_steps(store), False)
    run = with_episodes(store, causal=False)
    return (*read_steps(run.store), True)


def layer_of(source, which: str) -> ox.Store:
    """`layer` of a saved graph or store folder; the steps are derived (in memory) when it has none."""
    from rsk.kb.graph.store import open_store

    store = open_store(source, read_only=True)
    try:
        if which == "steps" and not has_steps(store):
            run = with_episodes(store, causal=False)
            return layer(run.store, which)
        return layer(store, which)
    finally:
        store.close()
