"""Smoothing clip observations into steps: Viterbi over step states under the ontology's task grammar.

    obs = [observation("human grasp glass_cup", 0.5, 1.5, probs=[1.0, 0.9, 0.8]), ...]
    steps = decode(obs, TaskGrammar.load())     # [Step(key=StepKey(...), first=0, last=3, ...), ...]
    now = filtered(obs, TaskGrammar.load())     # [(StepKey(...), poured, probability), ...] at the last clip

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

Online (what a robot knows at a clip), `filtered` gives the probability of each step state at the last clip
given the clips so far: the forward algorithm over the same states, words and successors, with two things
Viterbi over a whole run does not need: how long the current step has lasted (the learned step lengths: a
step past its usual length is probably over) and the captioner's lag (the first clip of a step often still
reports the step before, since its window mostly shows that one).
"""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Iterable, Sequence

import numpy as np

from rsk.kb.episodes.grammar import FREE, HOLDING, TaskGrammar

GRAMMAR_PENALTY = math.log(1e-6)
SLOTS = ("agent", "action", "obj", "substance", "destination")
_ALTERNATIVES = 4.0  # how many other words a wrong word is spread over
_MISSING = math.log(0.05)  # a word the step has and the clip did not say (or the other way round)
_FLOOR, _CEIL = 0.02, 0.995
# The captioner's lag: P(a clip says what it says | the step changed from b to c at it) is the mixture
# LAG P(says | b) + (1 - LAG) P(says | c). Measured on a development render (seed 1 of the stream and
# complex splits, never the evaluation videos; benchmarks/bench_episodes.py prints it): the first clip of a
# step said the step before in 26 % of 146 cases and its own in 44 %, later clips their own in 69 % and the
# one before in 2 %; so LAG = (0.26 - 0.02) / (0.69 - 0.02) = 1 - 0.44 / 0.69 = 0.36.
LAG = 0.36
LONG_TAIL = 0.1  # share of steps whose length has no typical value (a pause, a slow reach)
MAX_DWELL = 16  # clips of a step the filter counts; longer stays end at a constant rate
MIN_CHUNK = 24  # clips decoded together before a stream is cut at a confident free-hand clip
MAX_CHUNK = 160  # clips decoded together at most
CONTEXT_PRIOR = 2.0  # a workcell's learned transitions count n / (n + 2) against the table of all videos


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
    # what the clip's agent is about to act on, in the captioner's words: action word -> (object word,
    # probability), for the actions the captioner was asked about (rs:anticipation)
    anticipation: dict[str, tuple[str, float]] = field(default_factory=dict)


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
    anticipation: dict[str, tuple[str, float]] = field(default_factory=dict)  # its last clip's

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
                confidence: float | None = None, ref: str | None = None, linker=None,
                key: StepKey | None = None, anticipation: Iterable[Sequence] = ()) -> Observation:
    """An Observation from a caption sentence and its per-word probabilities (as the captioner gives).
    `key`: the sentence's StepKey when already parsed (many clips say the same sentence);
    `anticipation`: (action, word, probability) triples (rsk.clip.ClipObservation.anticipation)."""
    from rsk.errors import ParseError
    from rsk.kb.ontology.command import parse

    conf = 1.0 if confidence is None else float(confidence)
    if not text:
        return Observation(start, end, None, {}, conf, ref, text)
    if key is None:
        try:
            key = key_from_command(parse(text, linker))
        except ParseError:
            return Observation(start, end, None, {}, conf, ref, text)
    return Observation(start, end, key, slot_probabilities(key, text, probs, conf), conf, ref, text,
                       anticipated(key, anticipation, linker))


def anticipated(key: StepKey, anticipation: Iterable[Sequence], linker=None) -> dict[str, tuple[str, float]]:
    """The (action -> (object word, probability)) of a clip's anticipation that make a step of its agent:
    `<agent> <action> <word>` must parse to that action on that object (else the entry is dropped)."""
    out: dict[str, tuple[str, float]] = {}
    if key.agent is None:
        return out
    for entry in anticipation:
        try:
            action, word, p = str(entry[0]), str(entry[1]), float(entry[2])
        except (TypeError, ValueError, IndexError):
            continue
        if not 0.0 <= p <= 1.0:
            continue
        said = _anticipated_key(f"{key.agent} {action} {word}", linker)
        if said is not None and said.action == action and said.obj:
            out[action] = (said.obj, p)
    return out


@lru_cache(maxsize=4096)  # bounded: a graph from elsewhere may hold a new word in every clip
def _anticipated_key(text: str, linker) -> StepKey | None:
    """The StepKey of an anticipated sentence, parsed once per sentence (a few dozen in a run)."""
    from rsk.errors import ParseError
    from rsk.kb.ontology.command import parse

    try:
        return key_from_command(parse(text, linker))
    except ParseError:
        return None


def slot_probabilities(key: StepKey, text: str, probs: Sequence[float] | None, confidence: float) -> dict[str, float]:
    """The probability of each slot's word: the captioner's probability of the token that says it."""
    words = text.lower().split()
    p = list(probs) if probs is not None and len(probs) == len(words) else [confidence] * len(words)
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
        slot_probs[slot] = float(p[positions[0]]) if positions else confidence
    return slot_probs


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


def _model(observations: Sequence[Observation], grammar: TaskGrammar, hop: float):
    """(states, log transition matrix (S, S), log emissions (T, S), log start (S,)) of these clips."""
    states = candidates(observations, grammar)
    if not states:
        return states, None, None, None
    trans = _transitions(tuple(states), grammar, hop)
    emit = emissions(observations, states)  # (T, S)
    start = np.array([0.0 if grammar.hand_before.get(s.key.action) != HOLDING and not s.poured else GRAMMAR_PENALTY
                      for s in states])
    return states, trans, emit, start


def _codes(values) -> np.ndarray:
    """Equal values get equal integers (None is a value of its own)."""
    seen: dict = {}
    return np.array([seen.setdefault(v, len(seen)) for v in values], dtype=np.int64)


def emissions(observations: Sequence[Observation], states: Sequence[_State]) -> np.ndarray:
    """(T, S): `emission` of every clip under every state, a slot at a time over all states at once."""
    out = np.zeros((len(observations), len(states)))
    words = {slot: [getattr(st.key, slot) for st in states] for slot in SLOTS}
    vocab = {slot: {w: i for i, w in enumerate(dict.fromkeys(w for w in ws if w is not None))} for slot, ws in words.items()}
    meant = {slot: np.array([-1 if w is None else vocab[slot][w] for w in ws]) for slot, ws in words.items()}
    for t, obs in enumerate(observations):
        if obs.key is None:
            continue
        row = out[t]
        for slot in SLOTS:
            said = getattr(obs.key, slot)
            m = meant[slot]
            if said is None:
                row += np.where(m < 0, 0.0, _MISSING)
                continue
            p = min(_CEIL, max(_FLOOR, obs.probs.get(slot, obs.confidence)))
            code = vocab[slot].get(said, -2)
            row += np.where(m < 0, _MISSING, np.where(m == code, math.log(p), math.log((1.0 - p) / _ALTERNATIVES)))
    return out


def _transitions(states: tuple, grammar: TaskGrammar, hop: float) -> np.ndarray:
    """The log transition matrix of these states (`transition` for every pair, computed on arrays), kept
    on the grammar: online, the same states recur clip after clip."""
    cache = grammar.cache
    key = ("transitions", states, round(hop, 4))
    trans = cache.get(key)
    if trans is None:
        trans = transition_matrix(states, grammar, hop)
        if len(cache) >= 256:
            cache.pop(next(iter(cache)))
        cache[key] = trans
    return trans


def transition_matrix(states: Sequence[_State], grammar: TaskGrammar, hop: float) -> np.ndarray:
    """(S, S): `transition(grammar, a, b, hop)` for every pair of states, as array operations (a stream
    of many objects has hundreds of candidate states)."""
    n = len(states)
    keys = [st.key for st in states]
    phases = [grammar.phase(k.action, st.poured) for k, st in zip(keys, states)]
    stay = np.array([grammar.stay(ph, hop) for ph in phases])
    agent, action = _codes(k.agent for k in keys), [k.action for k in keys]
    obj, key_code = _codes(k.obj for k in keys), _codes(keys)
    sub_values = [k.substance for k in keys]
    sub = _codes(sub_values)
    no_sub = np.array([v is None for v in sub_values])
    poured = np.array([st.poured for st in states])
    is_pour = np.array([a == "pour" for a in action])
    is_grasp = np.array([a == "grasp" for a in action])
    is_release = np.array([a == "release" for a in action])
    holds_after = np.array([_hand_after(grammar, st) == HOLDING for st in states])
    holds_before = np.array([grammar.hand_before.get(a) == HOLDING for a in action])
    words = sorted(set(action))
    allowed_table = np.array([[grammar.allows(x, y) for y in words] for x in words])
    act = np.array([words.index(a) for a in action])
    allowed = allowed_table[act[:, None], act[None, :]]

    same_agent = agent[:, None] == agent[None, :]
    penalty = np.zeros((n, n))
    penalty += np.where(same_agent & ~allowed, GRAMMAR_PENALTY, 0.0)
    penalty += np.where(~same_agent & (holds_after[:, None] | holds_before[None, :]), GRAMMAR_PENALTY, 0.0)
    holding = same_agent & holds_after[:, None]
    penalty += np.where(holding & (obj[:, None] != obj[None, :]), GRAMMAR_PENALTY, 0.0)
    other_sub = sub[:, None] != sub[None, :]
    penalty += np.where(holding & is_pour[:, None] & other_sub & ~no_sub[None, :], GRAMMAR_PENALTY, 0.0)
    penalty += np.where(holding & ~is_pour[:, None] & ~is_grasp[:, None] & ~is_release[None, :] & other_sub,
                        GRAMMAR_PENALTY, 0.0)
    expected_poured = holding & holds_before[None, :] & (poured[:, None] | is_pour[:, None])
    penalty += np.where(poured[None, :] != expected_poured, GRAMMAR_PENALTY, 0.0)

    names = sorted(set(phases))
    ph = np.array([names.index(x) for x in phases])
    table = {}
    for same in (True, False):
        t = np.full((len(names), len(names)), 1e-3)
        for i, name in enumerate(names):
            for nxt, q in grammar.next_phases(name, same).items():
                if nxt in names:
                    t[i, names.index(nxt)] = q
        table[same] = t
    p_phase = np.where(same_agent, table[True][ph[:, None], ph[None, :]], table[False][ph[:, None], ph[None, :]])
    out = np.log(1.0 - stay)[:, None] + np.log(p_phase) + penalty
    out[key_code[:, None] == key_code[None, :]] = GRAMMAR_PENALTY * 2
    np.fill_diagonal(out, np.log(stay))
    return out


def _viterbi(observations: Sequence[Observation], grammar: TaskGrammar, hop: float) -> list[_State]:
    states, trans, emit, start = _model(observations, grammar, hop)
    if not states:
        return []
    n = len(states)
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


def _lagged(emit_t: np.ndarray, lag: float) -> np.ndarray:
    """log P(clip t says what it says | step b at clip t-1, step c at clip t), (S, S): a clip that opens a
    new step may still report the step before (the captioner sees a window that mostly shows it)."""
    if lag <= 0:
        return np.broadcast_to(emit_t[None, :], (len(emit_t), len(emit_t)))
    mixed = np.logaddexp(math.log(lag) + emit_t[:, None], math.log(1.0 - lag) + emit_t[None, :])
    np.fill_diagonal(mixed, emit_t)
    return mixed


def _hazards(states: Sequence[_State], grammar: TaskGrammar, hop: float, dwell: int) -> np.ndarray:
    """(S, dwell): P(a step ends after its d-th clip | it lasted d clips), d = 1..dwell (the last row
    stands for every longer stay). Step lengths are normal with the learned mean and spread of their
    phase, mixed with a share (LONG_TAIL) of lengths without a typical value (geometric, same mean)."""
    out = np.empty((len(states), dwell))
    d = np.arange(1, dwell + 1)
    cache: dict[str, np.ndarray] = {}
    for i, st in enumerate(states):
        phase = grammar.phase(st.key.action, st.poured)
        h = cache.get(phase)
        if h is None:
            mean = grammar.durations.get(phase, 1.5)
            sd = math.hypot(grammar.spreads.get(phase, mean / 2), hop / 2)  # + the clips' quantisation
            cdf = lambda x: 0.5 * (1 + np.vectorize(math.erf)((x - mean) / (sd * math.sqrt(2))))  # noqa: E731
            normal = cdf((d + 0.5) * hop) - np.where(d == 1, 0.0, cdf((d - 0.5) * hop))
            normal = normal / max(normal.sum(), 1e-12)
            q = min(0.95, hop / max(mean, hop))
            geometric = q * (1 - q) ** (d - 1)
            pmf = (1 - LONG_TAIL) * normal + LONG_TAIL * geometric
            survive = np.concatenate([[1.0], 1.0 - np.cumsum(pmf)[:-1]])
            h = np.clip(pmf / np.maximum(survive, 1e-12), 0.01, 0.99)
            h[-1] = q  # a step that has lasted this long ends at the geometric rate
            cache[phase] = h
        out[i] = h
    return out


def filtered(observations: Sequence[Observation], grammar: TaskGrammar,
             lag: float | None = None) -> list[tuple[StepKey, bool, float]]:
    """P(the last clip's step | the clips so far): a forward filter over the decoder's step states and
    words, which also counts how long the current step has lasted (learned step lengths, so a step past
    its usual length is likely over) and lets the clip that opens a step still report the one before
    (LAG). Sums over every way the clips could have gone. (key, poured, probability), most probable first."""
    observations = list(observations)
    if not observations:
        return []
    lag = LAG if lag is None else lag
    hop = _hop(observations)
    states, trans, emit, start = _model(observations, grammar, hop)
    if not states:
        return []
    haz = _hazards(states, grammar, hop, MAX_DWELL)  # (S, D)
    move = np.exp(trans)  # P(next step | this one ends): the transitions without the stay
    np.fill_diagonal(move, 0.0)
    move /= np.maximum(move.sum(axis=1, keepdims=True), 1e-300)
    alpha = np.zeros((len(states), MAX_DWELL))  # (S, D): step and clips it has lasted
    alpha[:, 0] = np.exp(start + emit[0] - (start + emit[0]).max())
    alpha /= alpha.sum()
    for t in range(1, len(observations)):
        e = emit[t]
        top = e.max()
        leave = (alpha * haz).sum(axis=1)  # (S,)
        stay = alpha * (1.0 - haz)
        new = np.zeros_like(alpha)
        new[:, 1:] = stay[:, :-1]
        new[:, -1] += stay[:, -1]
        new *= np.exp(e - top)[:, None]
        new[:, 0] = leave @ (move * np.exp(_lagged(e, lag) - top))
        alpha = new / new.sum()
    p = alpha.sum(axis=1)
    order = np.argsort(-p)
    return [(states[i].key, states[i].poured, float(p[i])) for i in order]


def _hop(observations: Sequence[Observation]) -> float:
    ends = [o.end for o in observations]
    gaps = sorted(b - a for a, b in zip(ends, ends[1:]) if b > a)
    return gaps[len(gaps) // 2] if gaps else 0.5


def _chunks(observations: Sequence[Observation]) -> list[tuple[int, int]]:
    """[lo, hi) ranges decoded on their own: cut after a confident free-hand clip once a range has
    MIN_CHUNK clips (nothing held crosses the cut, so little is lost, and a range holds the words of a
    task or two, not the cross product of a whole day's), and at MAX_CHUNK clips regardless."""
    out, lo = [], 0
    n = len(observations)
    while n - lo > MIN_CHUNK:
        cut = None
        for i in range(lo + MIN_CHUNK - 1, min(n - 1, lo + MAX_CHUNK)):
            o = observations[i]
            if o.key is not None and o.key.action in ("empty_move", "none") and o.confidence >= 0.9:
                cut = i + 1
                break
        if cut is None:
            if n - lo <= MAX_CHUNK:
                break
            cut = lo + MAX_CHUNK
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
                          tuple(o.ref for o in observations[i : j + 1]),
                          _anticipation_for(key, observations[j])))
        i = j + 1
    return steps


def _anticipation_for(key: StepKey, last: Observation) -> dict[str, tuple[str, float]]:
    """A step's anticipation: its last clip's, where that clip's agent is the step's."""
    return last.anticipation if last.key is not None and last.key.agent == key.agent else {}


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


def expect_next(history: Sequence[Step], grammar: TaskGrammar, agents: Iterable[str] = (),
                workcell: Iterable[str] | None = None) -> Expected | None:
    """The most probable next step after the last of `history` (time-ordered steps so far)."""
    options = next_steps(history, grammar, agents, workcell)
    if not options:
        return None
    key, p = max(options.items(), key=lambda kv: kv[1])
    return Expected(key, round(p, 4))


def next_steps(history: Sequence[Step], grammar: TaskGrammar, agents: Iterable[str] = (),
               workcell: Iterable[str] | None = None) -> dict[StepKey, float]:
    """P(next step | the steps so far): the learned successors of the last step's phase that the grammar
    allows, the same agent or the other one, with the objects they will act on where the history tells.

    `workcell`: the agents known to work where the run was filmed (a robot knows it is there). Where the
    learned table has that workcell's videos with this step after the step before it, what they did next
    is mixed in, weighed n / (n + CONTEXT_PRIOR) for n such transitions: after a pointing, a human who
    shares the cell with a robot hands over, where a human alone grasps."""
    if not history:
        return {}
    current = history[-1]
    key = current.key
    phase = grammar.phase(key.action, current.poured)
    cell = list(workcell or ())
    known_agents = list(dict.fromkeys([*(s.key.agent for s in history if s.key.agent), *agents, *cell]))
    out: dict[StepKey, float] = {}
    learned: dict[StepKey, list[tuple[str, float]]] = {}  # per candidate: (its next phase, its object's probability)
    for same_agent in (True, False):
        others = [a for a in reversed(known_agents) if a != key.agent]
        if not same_agent and not others:
            continue
        share = _agent_share(grammar, phase)[same_agent]
        for nxt_phase, p in grammar.next_phases(phase, same_agent).items():
            action = grammar._action_of(nxt_phase)
            agent = key.agent if same_agent else others[0]
            arguments = _arguments(history, key, action, same_agent, grammar)
            seen = current.anticipation.get(action) if same_agent else None
            named = 1.0
            if arguments[0] is None and seen is not None:  # the object the agent reaches for, as the model saw it
                arguments, named = (seen[0], None, None), seen[1]
            candidate = StepKey(agent, action, *arguments)
            out[candidate] = out.get(candidate, 0.0) + share * p * named
            if cell:  # the workcell's table is read below
                learned.setdefault(candidate, []).append((("" if same_agent else "other:") + nxt_phase, named))
    row = grammar.in_workcell(workcell_name(cell), "^" if len(history) == 1 else _relative(history[-2], current, grammar),
                              phase) if cell else None
    if not row or not out:
        return out
    n = sum(row.values())
    weight = n / (n + CONTEXT_PRIOR)
    total = sum(out.values())
    # P(phase | workcell, step before, step) times the probability of the candidate's object, as above
    return {c: (1 - weight) * p / total + weight * sum(row.get(ph, 0.0) / n * named for ph, named in learned[c])
            for c, p in out.items()}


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


def learn_transitions(videos, grammar: TaskGrammar | None = None, source: str = "",
                      agents: Sequence[Iterable[str]] | None = None) -> dict:
    """The transition table from annotated videos: each a time-ordered list of (start s, end s, sentence).

    Counts how often each phase follows each phase (`other:` when the agent changes), and the mean length
    of each phase in seconds with its standard deviation; what the table holds is what TaskGrammar.load reads.
    `contexts` counts the same per workcell (the set of agents present: `agents[i]` for video i, else the
    agents its sentences name) and per step before (`^` at the start of a video): the table
    `next_steps(..., workcell=...)` reads when a run declares who works there.
    """
    base = grammar or TaskGrammar.load(transitions={})
    counts: dict[str, dict[str, float]] = {}
    contexts: dict[str, dict[str, dict[str, float]]] = {}
    lengths: dict[str, list[float]] = {}
    for v, segments in enumerate(videos):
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
        present = agents[v] if agents is not None and agents[v] else (s.key.agent for s in steps)
        cell = contexts.setdefault(workcell_name(present), {})
        for i, (s, nxt) in enumerate(zip(steps, steps[1:])):
            if nxt.start - s.end > 1.0:  # a gap in the annotation: not a transition
                continue
            here = base.phase(s.key.action, s.poured)
            there = base.phase(nxt.key.action, nxt.poured)
            prefix = "" if s.key.agent == nxt.key.agent else "other:"
            row = counts.setdefault(here, {})
            row[prefix + there] = row.get(prefix + there, 0) + 1
            before = "^" if i == 0 or s.start - steps[i - 1].end > 1.0 else _relative(steps[i - 1], s, base)
            row = cell.setdefault(f"{before} {here}", {})
            row[prefix + there] = row.get(prefix + there, 0) + 1
        for s in steps:
            lengths.setdefault(base.phase(s.key.action, s.poured), []).append(s.end - s.start)
    return {
        "source": source,
        "videos": len(videos),
        "counts": {k: dict(sorted(v.items())) for k, v in sorted(counts.items())},
        "durations": {k: round(sum(v) / len(v), 3) for k, v in sorted(lengths.items())},
        "spreads": {k: round(statistics.pstdev(v), 3) for k, v in sorted(lengths.items())},
        "contexts": {cell: {k: dict(sorted(v.items())) for k, v in sorted(rows.items())}
                     for cell, rows in sorted(contexts.items()) if rows},
    }


def workcell_name(agents: Iterable[str | None]) -> str:
    """The key of a set of agents in the learned table: their words, sorted, joined by `+`."""
    return "+".join(sorted({a for a in agents if a}))


def _relative(before: Step, step: Step, grammar: TaskGrammar) -> str:
    """The phase of the step before `step`, `other:` when another agent took it."""
    return ("" if before.key.agent == step.key.agent else "other:") + grammar.phase(before.key.action, before.poured)


def parse_workcell(text: str | None) -> tuple[str, ...] | None:
    """`--agents human,wam` -> ('human', 'wam'): the agents that work where the camera is, each the command
    word of a class the ontology puts under rs:Manipulator; UsageError for another word, naming the words."""
    if text is None:
        return None
    from rsk.errors import UsageError
    from rsk.kb.ontology.index import Ontology
    from rsk.kb.rdf import RS_NS

    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words:
        raise UsageError("--agents: name the agents that work there, comma-separated, e.g. --agents human,wam")
    onto = Ontology.load()
    known = sorted({w for t in onto.descendants(RS_NS + "Manipulator") for w in [onto.command_word(t)] if w})
    for word in words:
        if word not in known:
            raise UsageError(f"--agents: {word!r} is not an agent word of the ontology; use some of "
                             f"{', '.join(known)}, comma-separated")
    return tuple(dict.fromkeys(words))
