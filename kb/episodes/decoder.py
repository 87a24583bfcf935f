"""Smoothing clip observations into steps: Viterbi over step states under the ontology's task grammar.

    obs = [observation("human grasp glass_cup", 0.5, 1.5, probs=[1.0, 0.9, 0.8]), ...]
    steps = decode(obs, TaskGrammar.load())     # [Step(key=StepKey(...), first=0, last=3, ...), ...]

An observation is what one clip says (agent, action, object, substance, destination) with a probability
per word; it may come from a captioner, from per-clip action evidence of any recogniser, or from
annotations. Nothing here knows torch or the synthetic data.

The hidden state of a clip is the step it belongs to: a StepKey plus whether the held object has been
poured from since it was grasped. Transitions: stay in the step (learned mean step length), or move to a
step the grammar allows after it, with the learned frequency of that successor; the held object stays the
same from the grasp to the release, and what a step says the object contains (its `with`, or a pour's
substance) stays until a pour. A transition the grammar forbids is not impossible, only very unlikely
(GRAMMAR_PENALTY), so what many confident clips say survives even when it breaks a rule: smoothing
removes flicker, not evidence. Emission: each word the clip said counts with its own probability.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable, Sequence

import numpy as np

from rsk.kb.episodes.grammar import FREE, HOLDING, TaskGrammar

GRAMMAR_PENALTY = math.log(1e-6)
SLOTS = ("agent", "action", "obj", "substance", "destination")
_ALTERNATIVES = 4.0  # how many other words a wrong word is spread over
_MISSING = math.log(0.05)  # a word the step has and the clip did not say (or the other way round)
_FLOOR, _CEIL = 0.02, 0.995
MAX_CHUNK = 160  # clips decoded together; longer streams are cut at confident free-hand clips


@dataclass(frozen=True)
class StepKey:
    """What a step says: a command with its words in slots (tokens of the command language)."""

    agent: str | None
    action: str  # grasp, hold, move, pour, release, point, intend, empty_move, none
    obj: str | None = None  # the object acted on; for a pour its source
    substance: str | None = None  # what the object holds (`with`), or what is poured
    destination: str | None = None

    @property
    def sentence(self) -> str:
        if self.action == "none":
            return f"{self.agent} none" if self.agent else "none"
        if self.action == "empty_move":
            return f"{self.agent} empty_move"
        if self.action == "pour":
            text = f"{self.agent} pour {self.substance or 'something'}"
            text += f" from {self.obj}" if self.obj else ""
            return text + (f" to {self.destination}" if self.destination else "")
        text = f"{self.agent} {self.action} {self.obj or 'something'}"
        return text + (f" with {self.substance}" if self.substance and self.action not in ("point", "intend") else "")

    @property
    def container(self) -> str | None:
        """The container the step acts on (a pour's source), or None for an empty move."""
        return self.obj


@dataclass
class Observation:
    """One clip: its interval, what it said (None when it said nothing usable) and how sure it was."""

    start: float
    end: float
    key: StepKey | None
    probs: dict[str, float] = field(default_factory=dict)  # slot -> probability of its word
    confidence: float = 1.0
    ref: str | None = None  # the clip's IRI, or any id
    text: str | None = None


@dataclass
class Step:
    """A run of clips given one StepKey; `first`/`last` index the observations."""

    key: StepKey
    first: int
    last: int
    start: float
    end: float
    confidence: float
    poured: bool = False  # the held object had been poured from before this step
    refs: tuple = ()

    @property
    def clips(self) -> int:
        return self.last - self.first + 1


def key_from_command(command) -> StepKey:
    """A parsed rsk.kb.ontology.command.Command as a StepKey (tokens of its words)."""
    from rsk.kb.ontology.terms import RS

    roles = {str(r).rsplit("#", 1)[-1]: link.token for r, link in command.roles.items()}
    words = command.tokens
    if words == ("none",) or (len(words) >= 2 and words[1] == "none"):
        return StepKey(roles.get("hasAgent"), "none")
    action = words[1] if len(words) > 1 else "none"
    if action == "move" and len(words) > 2 and words[2] == "empty":
        action = "empty_move"
    agent = roles.get("hasAgent")
    if action == "pour":
        return StepKey(agent, "pour", roles.get("hasSource"), roles.get("hasPatient"), roles.get("hasDestination"))
    if action == "empty_move":
        return StepKey(agent, "empty_move")
    substance = None
    for container, content in command.contents:
        substance = content.token
    if action == "intend" and command.intended is not None:
        action = "intend"
    return StepKey(agent, action, roles.get("hasPatient"), substance)


def observation(text: str | None, start: float, end: float, probs: Sequence[float] | None = None,
                confidence: float | None = None, ref: str | None = None, linker=None) -> Observation:
    """An Observation from a caption sentence and its per-word probabilities (as the captioner gives)."""
    from rsk.errors import ParseError
    from rsk.kb.ontology.command import parse

    conf = 1.0 if confidence is None else float(confidence)
    if not text:
        return Observation(start, end, None, {}, conf, ref, text)
    try:
        key = key_from_command(parse(text, linker))
    except ParseError:
        return Observation(start, end, None, {}, conf, ref, text)
    words = text.lower().split()
    p = list(probs) if probs is not None and len(probs) == len(words) else [conf] * len(words)
    slot_probs: dict[str, float] = {}
    for slot in SLOTS:
        word = getattr(key, slot)
        if word is None:
            continue
        if slot == "action":
            word = "move" if word == "empty_move" and "empty" in words else word
        positions = [i for i, w in enumerate(words) if w == word]
        if slot == "agent":
            positions = positions[:1]
        elif positions and slot != "action":
            positions = [i for i in positions if i >= 2] or positions
        slot_probs[slot] = float(p[positions[0]]) if positions else conf
    return Observation(start, end, key, slot_probs, conf, ref, text)


# --- the model ---------------------------------------------------------------------------------------


def emission(obs: Observation, key: StepKey) -> float:
    """log P(what the clip said | the clip belongs to a step `key`), word by word."""
    if obs.key is None:
        return 0.0
    total = 0.0
    for slot in SLOTS:
        said, meant = getattr(obs.key, slot), getattr(key, slot)
        if said is None and meant is None:
            continue
        if said is None or meant is None:
            total += _MISSING
            continue
        p = min(_CEIL, max(_FLOOR, obs.probs.get(slot, obs.confidence)))
        total += math.log(p) if said == meant else math.log((1.0 - p) / _ALTERNATIVES)
    return total


@dataclass(frozen=True)
class _State:
    key: StepKey
    poured: bool = False


def _hand_after(grammar: TaskGrammar, state: _State) -> str:
    after = grammar.hand_after.get(state.key.action, "same")
    if after == "same":
        return FREE if state.key.action in ("none",) else after
    return after


def transition(grammar: TaskGrammar, a: _State, b: _State, hop: float) -> float:
    """log P(next clip in state b | this clip in state a)."""
    phase_a = grammar.phase(a.key.action, a.poured)
    stay = grammar.stay(phase_a, hop)
    if a == b:
        return math.log(stay)
    same_agent = a.key.agent == b.key.agent
    penalty = 0.0
    if a.key == b.key:  # only the poured flag differs: not a step change
        return GRAMMAR_PENALTY * 2
    if same_agent and not grammar.allows(a.key.action, b.key.action):
        penalty += GRAMMAR_PENALTY
    if not same_agent and (_hand_after(grammar, a) == HOLDING or grammar.hand_before.get(b.key.action) == HOLDING):
        penalty += GRAMMAR_PENALTY  # one agent at a time, handing over from a free hand
    holding = same_agent and _hand_after(grammar, a) == HOLDING
    if holding:
        if b.key.obj != a.key.obj:
            penalty += GRAMMAR_PENALTY  # the held object is the same until it is released
        if a.key.action == "pour":  # a pour may empty its source, or leave some in it
            if b.key.substance not in (a.key.substance, None):
                penalty += GRAMMAR_PENALTY
        elif a.key.action != "grasp" and b.key.action != "release" and b.key.substance != a.key.substance:
            penalty += GRAMMAR_PENALTY  # contents change only by pouring (a grasp does not say them)
    expected_poured = holding and grammar.hand_before.get(b.key.action) == HOLDING and (a.poured or a.key.action == "pour")
    if b.poured != expected_poured:
        penalty += GRAMMAR_PENALTY
    phases = grammar.next_phases(phase_a, same_agent)
    p_phase = phases.get(grammar.phase(b.key.action, b.poured), 1e-3)
    return math.log(1.0 - stay) + math.log(p_phase) + penalty


def candidates(observations: Sequence[Observation], grammar: TaskGrammar) -> list[_State]:
    """Step states worth considering for these clips: every key said, and the keys that the same words
    could form (the held object said in one clip with the contents said in another, ...)."""
    keys = [o.key for o in observations if o.key is not None]
    agents = sorted({k.agent for k in keys if k.agent})
    held = sorted({k.obj for k in keys if k.obj and k.action in ("grasp", "hold", "move", "pour", "release")})
    pointed = sorted({k.obj for k in keys if k.obj and k.action in ("point", "intend")})
    substances = sorted({k.substance for k in keys if k.substance})
    destinations = sorted({k.destination for k in keys if k.destination})
    out: set[StepKey] = set(keys)
    for agent in agents:
        out.add(StepKey(agent, "empty_move"))
        for obj in held:
            out.add(StepKey(agent, "grasp", obj))
            out.add(StepKey(agent, "release", obj))
            for s in [None, *substances]:
                out.add(StepKey(agent, "hold", obj, s))
                out.add(StepKey(agent, "move", obj, s))
            for s in substances:
                for d in destinations:
                    if d != obj:
                        out.add(StepKey(agent, "pour", obj, s, d))
        for obj in pointed:
            out.add(StepKey(agent, "point", obj))
    states = []
    for key in sorted(out, key=lambda k: k.sentence):
        states.append(_State(key, False))
        if grammar.holds_object(key.action) and key.action != "grasp":
            states.append(_State(key, True))
    return states


def _viterbi(observations: Sequence[Observation], grammar: TaskGrammar, hop: float) -> list[_State]:
    states = candidates(observations, grammar)
    if not states:
        return []
    n = len(states)
    trans = np.empty((n, n))
    for i, a in enumerate(states):
        for j, b in enumerate(states):
            trans[i, j] = transition(grammar, a, b, hop)
    emit = np.array([[emission(o, s.key) for s in states] for o in observations])  # (T, S)
    start = np.array([0.0 if grammar.hand_before.get(s.key.action) != HOLDING and not s.poured else GRAMMAR_PENALTY
                      for s in states])
    delta = start + emit[0]
    back = np.zeros((len(observations), n), dtype=np.int64)
    for t in range(1, len(observations)):
        scores = delta[:, None] + trans  # (S_prev, S)
        back[t] = np.argmax(scores, axis=0)
        delta = scores[back[t], np.arange(n)] + emit[t]
    path = [int(np.argmax(delta))]
    for t in range(len(observations) - 1, 0, -1):
        path.append(int(back[t, path[-1]]))
    return [states[i] for i in reversed(path)]


def _hop(observations: Sequence[Observation]) -> float:
    ends = [o.end for o in observations]
    gaps = sorted(b - a for a, b in zip(ends, ends[1:]) if b > a)
    return gaps[len(gaps) // 2] if gaps else 0.5


def _chunks(observations: Sequence[Observation]) -> list[tuple[int, int]]:
    """[lo, hi) ranges of at most MAX_CHUNK clips, cut after a confident free-hand clip."""
    out, lo = [], 0
    n = len(observations)
    while n - lo > MAX_CHUNK:
        cut = lo + MAX_CHUNK
        for i in range(lo + MAX_CHUNK - 1, lo + MAX_CHUNK // 2, -1):
            o = observations[i]
            if o.key is not None and o.key.action in ("empty_move", "none") and o.confidence >= 0.9:
                cut = i + 1
                break
        out.append((lo, cut))
        lo = cut
    if lo < n:
        out.append((lo, n))
    return out


def decode_states(observations: Sequence[Observation], grammar: TaskGrammar) -> list[tuple[StepKey, bool]]:
    """The most probable (step key, poured) of every clip."""
    hop = _hop(observations)
    path: list[tuple[StepKey, bool]] = []
    for lo, hi in _chunks(observations):
        part = observations[lo:hi]
        decoded = _viterbi(part, grammar, hop)
        if not decoded:  # nothing usable said: keep what was said
            path += [(o.key or StepKey(None, "none"), False) for o in part]
        else:
            path += [(s.key, s.poured) for s in decoded]
    return path


def steps_from_path(observations: Sequence[Observation], path: Sequence[tuple[StepKey, bool]]) -> list[Step]:
    """Runs of clips with one key, with intervals between the clips' last frames (a clip is labelled
    by what happens at its end): a step starts half a hop before its first clip ends."""
    steps: list[Step] = []
    hop = _hop(observations)
    i = 0
    while i < len(path):
        j = i
        while j + 1 < len(path) and path[j + 1][0] == path[i][0]:
            j += 1
        key, poured = path[i]
        start = observations[i].start if i == 0 else max(observations[i].start, observations[i].end - hop / 2)
        end = observations[j].end if j == len(path) - 1 else observations[j].end + hop / 2
        agree = [o.confidence if o.key == key else 0.0 for o in observations[i : j + 1]]
        steps.append(Step(key, i, j, start, end, float(sum(agree) / len(agree)), poured,
                          tuple(o.ref for o in observations[i : j + 1])))
        i = j + 1
    return steps


def decode(observations: Sequence[Observation], grammar: TaskGrammar | None = None) -> list[Step]:
    """Smoothed steps of a time-ordered sequence of clip observations."""
    grammar = grammar or TaskGrammar.load()
    observations = list(observations)
    if not observations:
        return []
    return steps_from_path(observations, decode_states(observations, grammar))


def raw_steps(observations: Sequence[Observation]) -> list[Step]:
    """Steps without smoothing: consecutive clips that say the same thing (the baseline)."""
    path = [(o.key or StepKey(None, "none"), False) for o in observations]
    return steps_from_path(list(observations), path)


# --- what comes next ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Expected:
    """The expected next step: its words (some may be unknown: None) and probability."""

    key: StepKey
    probability: float


def expect_next(history: Sequence[Step], grammar: TaskGrammar, agents: Iterable[str] = ()) -> Expected | None:
    """The most probable next step after the last of `history` (time-ordered steps so far)."""
    if not history:
        return None
    current = history[-1]
    key = current.key
    phase = grammar.phase(key.action, current.poured)
    known_agents = list(dict.fromkeys([*(s.key.agent for s in history if s.key.agent), *agents]))
    best: tuple[float, StepKey] | None = None
    for same_agent in (True, False):
        others = [a for a in reversed(known_agents) if a != key.agent]
        if not same_agent and not others:
            continue
        share = _agent_share(grammar, phase)[same_agent]
        for nxt_phase, p in grammar.next_phases(phase, same_agent).items():
            action = grammar._action_of(nxt_phase)
            agent = key.agent if same_agent else others[0]
            guess = _arguments(history, key, action, same_agent, grammar)
            candidate = StepKey(agent, action, *guess)
            score = share * p
            if best is None or score > best[0]:
                best = (score, candidate)
    return Expected(best[1], round(best[0], 4)) if best else None


def _agent_share(grammar: TaskGrammar, phase: str) -> dict[bool, float]:
    row = grammar.counts.get(phase, {})
    other = sum(v for k, v in row.items() if k.startswith("other:")) + 0.5
    same = sum(v for k, v in row.items() if not k.startswith("other:")) + 0.5
    return {True: same / (same + other), False: other / (same + other)}


def _arguments(history: Sequence[Step], key: StepKey, action: str, same_agent: bool,
               grammar: TaskGrammar) -> tuple[str | None, str | None, str | None]:
    """(object, substance, destination) of an expected step: the held object stays the held object;
    a grasp after a pointing is of the pointed object."""
    if action in ("empty_move", "none"):
        return None, None, None
    holding = same_agent and _hand_after(grammar, _State(key)) == HOLDING
    if holding:
        substance = key.substance
        if action == "pour":
            destination = next((s.key.destination for s in reversed(history) if s.key.destination), None)
            return key.obj, substance, destination
        return key.obj, (None if key.action == "pour" else substance), None
    if action in ("grasp", "point", "intend"):
        for s in reversed(history):
            if s.key.action in ("grasp", "release"):
                break
            if s.key.action in ("point", "intend") and s.key.obj:
                return s.key.obj, None, None
    return None, None, None


def with_poured(steps: list[Step]) -> list[Step]:
    """The steps with `poured` recomputed from the sequence (for steps built from annotations)."""
    out, poured = [], {}
    for s in steps:
        agent = s.key.agent
        flag = poured.get(agent, False) and s.key.action in ("hold", "move", "release")
        out.append(replace(s, poured=flag))
        if s.key.action == "pour":
            poured[agent] = True
        elif s.key.action in ("release", "empty_move", "grasp"):
            poured[agent] = False
    return out


def learn_transitions(videos, grammar: TaskGrammar | None = None, source: str = "") -> dict:
    """The transition table from annotated videos: each a time-ordered list of (start s, end s, sentence).

    Counts how often each phase follows each phase (`other:` when the agent changes) and the mean length
    of each phase in seconds; what the table holds is what TaskGrammar.load reads.
    """
    base = grammar or TaskGrammar.load(transitions={})
    counts: dict[str, dict[str, float]] = {}
    lengths: dict[str, list[float]] = {}
    for segments in videos:
        steps = []
        for i, (a, b, text) in enumerate(segments):
            key = observation(text, a, b).key
            if key is None:
                continue
            if steps and steps[-1].key == key and abs(steps[-1].end - a) < 0.1:
                steps[-1].end = b
                continue
            steps.append(Step(key, i, i, a, b, 1.0))
        steps = with_poured(steps)
        for s, nxt in zip(steps, steps[1:]):
            if nxt.start - s.end > 1.0:  # a gap in the annotation: not a transition
                continue
            here = base.phase(s.key.action, s.poured)
            there = base.phase(nxt.key.action, nxt.poured)
            prefix = "" if s.key.agent == nxt.key.agent else "other:"
            row = counts.setdefault(here, {})
            row[prefix + there] = row.get(prefix + there, 0) + 1
        for s in steps:
            lengths.setdefault(base.phase(s.key.action, s.poured), []).append(s.end - s.start)
    return {
        "source": source,
        "videos": len(videos),
        "counts": {k: dict(sorted(v.items())) for k, v in sorted(counts.items())},
        "durations": {k: round(sum(v) / len(v), 3) for k, v in sorted(lengths.items())},
    }
