"""Words for what a camera saw, chosen by the ontology: objects, manipulators and actions of real video.

    grounder = Grounder.default()                          # the bundled ontology and task grammar
    words = grounder.ground(scene)                         # a captioner Scene of one clip (duck-typed)
    words.text, words.confidence, [(w.token, w.term, w.confidence) for w in words.words]

Perception (rsk.captioner.perception) measures; this module names. Three decisions, each a
probability; the sentence's confidence is their product times how sure perception is that the object it
names is the one acted on (the share of the run's manipulation seen there, `Grounded.acted_share`) and
that no more specific class is the object's (`Grounded.exact_share`: a label names the most specific
class, so a generic word is right word for word only as often as the evidence lies on its class itself):

- **The object** — the ImageNet head's probabilities of the acted-on region are synsets; the ontology's
  `skos:exactMatch` / `skos:closeMatch` turn each synset into the classes it is evidence for (its mass
  split among them, an exact match counting twice a close one), and each class passes its probability
  to every ancestor. The word is the most specific class holding more than `OBJECT_THRESHOLD` of the
  evidence (`coffee_mug`; for a water bottle, which is close to both plastic and hard bottles, no
  single class has more than half, so `bottle`; else `container`): a hierarchical decision that backs
  off up the taxonomy when the evidence is split. Its confidence is that class's share times the region's probability of being a
  known object at all.
- **The manipulator** — `human` or `robot` (the generic rs:RobotArm word) from the run's hand
  evidence; a make of arm is never guessed from an appearance the networks were not trained on.
- **The action** — a causal filter over the ontology's task grammar (kb.episodes.grammar: which step
  may follow which, how long a step lasts, learned transition rates): its state is the distribution
  over actions, each clip's measurements (did the object move, is the end effector at it, does
  anything move) weigh the states, so a grasp comes before a move and a release after one.

Every constant is set from what the measurement means (a third of an object's size in half a second is
an object being carried), never fitted to real clips. docs/real-video.md measures the result.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Iterable, Iterator, Mapping, Sequence

from rdflib import Graph, URIRef

from rsk.kb.ontology.linking import command_word
from rsk.kb.ontology.synsets import ancestors, synset_matches
from rsk.kb.ontology.terms import RS

OBJECT_THRESHOLD = 0.5  # a class is named when it holds more than half of the object evidence
MATCH_WEIGHT = {"exact": 2.0, "close": 1.0}  # how a synset's evidence splits among the classes it matches
HUMAN = RS.HumanHand
ROBOT = RS.RobotArm
ACTIONS = ("empty_move", "grasp", "hold", "move", "pour", "release")
# what the measurements mean (see the module docstring): logistic midpoints and widths
MOVED_SIZES = (0.3, 0.08)    # displacement in object sizes within a clip's new frames: carried
NEAR_SIZES = (1.0, 0.3)      # the end effector within about one object size of it: at the object
ACTIVE_SHARE = (0.15, 0.05)  # share of moving pixels around the object: a manipulator at work there
ANY_MOTION = (0.02, 0.01)    # share of moving pixels in the frame: something moves at all
FORBIDDEN = 1e-3             # a transition the grammar does not allow keeps this much weight
UNMEASURED_POUR = 0.3        # nothing measures a tilt: a carried object is more likely moved than poured


def _sigmoid(x: float, centre_width: tuple[float, float]) -> float:
    centre, width = centre_width
    return 1.0 / (1.0 + math.exp(-(x - centre) / width))


@dataclass(frozen=True)
class Word:
    """One word of a grounded sentence: its role, the term it stands for and how sure that is."""

    token: str
    role: str  # agent | action | patient | substance | source | destination | relation
    term: URIRef | None
    confidence: float


@dataclass(frozen=True)
class Grounded:
    """A sentence of the command language built from measurements, word by word."""

    words: tuple[Word, ...]
    distribution: Mapping[str, float] = field(default_factory=dict)  # the action filter's state
    seen: bool = True  # False: nothing to act on was seen, so only the manipulator's kind was measured
    # the share of the run's manipulation evidence (SceneObject.focus) on the object the sentence names:
    # how sure perception is that this is the object acted on (1 when it names none)
    acted_share: float = 1.0
    # the share of the named class's evidence that lies on that class itself, not on a more specific one
    # (NamedObject.exact): a label names the most specific class it can, so a generic word such as `bottle`,
    # named because the evidence is split between plastic and hard bottles, is right word for word only
    # this often (1 when the sentence names no object)
    exact_share: float = 1.0

    @property
    def tokens(self) -> list[str]:
        return [w.token for w in self.words]

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    @property
    def decisions(self) -> float:
        """The product of its words' decisions: each word right, given the object it names is the one
        acted on."""
        out = 1.0
        for w in self.words:
            if w.role != "relation":
                out *= w.confidence
        return out

    @property
    def confidence(self) -> float:
        """Probability that the whole sentence is right word for word: its decisions, that its object is the
        one acted on, and that no more specific class than the one it names is the object's."""
        return self.decisions * self.acted_share * self.exact_share


@dataclass(frozen=True)
class NamedObject:
    term: URIRef
    token: str
    confidence: float
    share: float  # the class's share of the object evidence
    exact: float = 1.0  # the share of that evidence on the class itself rather than on a subclass of it


class ObjectNamer:
    """Synset probabilities -> the most specific ontology class with enough evidence."""

    def __init__(self, ontology: Graph, threshold: float = OBJECT_THRESHOLD):
        self.ontology = ontology
        self.threshold = threshold
        self.matches: dict[str, dict[URIRef, float]] = {}  # wnid -> class -> share of its evidence
        for wnid, found in synset_matches(ontology).items():
            weights: dict[URIRef, float] = {}
            for m in found:
                if command_word(m.term, ontology):
                    weights[m.term] = max(weights.get(m.term, 0.0), MATCH_WEIGHT[m.kind])
            total = sum(weights.values())
            if total:
                self.matches[wnid] = {t: w / total for t, w in weights.items()}
        self._lineage: dict[URIRef, tuple[URIRef, ...]] = {}

    @property
    def synsets(self) -> list[str]:
        """The synsets the ontology maps to a named class: what perception should look for."""
        return sorted(self.matches)

    def lineage(self, term: URIRef) -> tuple[URIRef, ...]:
        """The term and its named ancestors that have a command word, nearest first."""
        if term not in self._lineage:
            chain = (term, *ancestors(term, self.ontology))
            self._lineage[term] = tuple(t for t in chain if command_word(t, self.ontology))
        return self._lineage[term]

    def distribution(self, synsets: Mapping[str, float]) -> tuple[dict[URIRef, float], float]:
        """(P(class | a known object) for every class and ancestor, P(a known object))."""
        total, _, mass = self._evidence(synsets)
        return total, mass

    def _evidence(self, synsets: Mapping[str, float]) -> tuple[dict[URIRef, float], dict[URIRef, float], float]:
        """(P(class | a known object) with its subclasses, P(exactly that class | a known object), P(a known
        object)): the synsets' evidence given to the classes they match, and passed up to every ancestor."""
        direct: dict[URIRef, float] = {}
        mass = 0.0
        for wnid, p in synsets.items():
            terms = self.matches.get(wnid)
            if not terms or p <= 0:
                continue
            mass += p
            for term, share in terms.items():
                direct[term] = direct.get(term, 0.0) + p * share
        if mass <= 0:
            return {}, {}, 0.0
        total: dict[URIRef, float] = {}
        for term, p in direct.items():
            for up in self.lineage(term):
                total[up] = total.get(up, 0.0) + p / mass
        return total, {t: p / mass for t, p in direct.items()}, min(1.0, mass)

    def name(self, synsets: Mapping[str, float]) -> NamedObject | None:
        dist, exact, mass = self._evidence(synsets)
        if not dist:
            return None
        passing = [t for t, p in dist.items() if p > self.threshold]
        if not passing:  # split everywhere: the most supported class with a word (its share is honest)
            passing = [max(dist, key=dist.get)]
        term = max(passing, key=lambda t: (len(self.lineage(t)), dist[t], str(t)))
        return NamedObject(term, command_word(term, self.ontology) or "", dist[term] * mass, dist[term],
                           min(1.0, exact.get(term, 0.0) / dist[term]))


class ActionFilter:
    """The distribution over a run's current action, updated clip by clip (a causal HMM filter).

    States are action words; transitions come from the task grammar (allowed successors, learned
    rates, mean step durations); an observation weighs each state by how well the clip's measurements
    fit it. One filter per run.
    """

    def __init__(self, grammar=None, hop: float = 0.5):
        if grammar is None:
            from rsk.kb.episodes.grammar import TaskGrammar

            grammar = TaskGrammar.load()
        self.grammar = grammar
        self.hop = hop
        self.states = [a for a in ACTIONS if a in grammar.successors or a in grammar.classes]
        self.belief = _normalised({a: 0.6 if a == "empty_move" else 0.4 / (len(self.states) - 1) for a in self.states})
        self._matrix = self._transitions()

    def _transitions(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for a in self.states:
            phase = self.grammar.phase(a)
            stay = self.grammar.stay(phase, self.hop)
            nxt: dict[str, float] = {}
            for name, p in self.grammar.next_phases(phase).items():
                word = self.grammar._action_of(name)
                if word in self.belief:
                    nxt[word] = nxt.get(word, 0.0) + p
            row = {b: FORBIDDEN for b in self.states}
            row[a] = stay
            total = sum(nxt.values())
            for b, p in nxt.items():
                if b != a:
                    row[b] += (1 - stay) * p / total
            out[a] = _normalised(row)
        return out

    @staticmethod
    def likelihoods(displacement: float, surroundings: float, reach: float, motion: float) -> dict[str, float]:
        """How well each action explains one clip's measurements of the acted-on object: how far it
        moved (its sizes), how much moves around it, how far the end effector is from it (its sizes),
        how much moves at all. A manipulator is at the object when either cue says so."""
        moved = _sigmoid(displacement, MOVED_SIZES)
        reached = 1.0 - _sigmoid(reach, NEAR_SIZES) if math.isfinite(reach) else 0.0
        active = _sigmoid(surroundings, ACTIVE_SHARE)
        near = 1.0 - (1.0 - reached) * (1.0 - active)
        anything = _sigmoid(motion, ANY_MOTION)
        still = 1.0 - moved
        return {
            "move": moved * (0.5 + 0.5 * near),
            "pour": UNMEASURED_POUR * moved * (0.5 + 0.5 * near),
            "grasp": still * near,
            "release": still * near,
            "hold": still * near * (1.0 - anything) + 1e-3,
            "empty_move": still * (1.0 - near) * (0.5 + 0.5 * anything) + 1e-3,
        }

    def update(self, likelihood: Mapping[str, float]) -> dict[str, float]:
        prior = {b: sum(self.belief[a] * self._matrix[a][b] for a in self.states) for b in self.states}
        self.belief = _normalised({b: prior[b] * likelihood.get(b, 1e-3) for b in self.states})
        return dict(self.belief)


def _normalised(d: dict[str, float]) -> dict[str, float]:
    total = sum(d.values())
    return {k: v / total for k, v in d.items()} if total > 0 else d


class Grounder:
    """Builds one run's sentences from perception; keep one per run (the action filter has state)."""

    def __init__(self, ontology: Graph, grammar=None, hop: float = 0.5):
        from rsk.kb.ontology.linking import Linker

        self.ontology = ontology
        self.namer = ObjectNamer(ontology)
        self.actions = ActionFilter(grammar, hop=hop)
        self.linker = Linker.for_graph(ontology)

    @classmethod
    def default(cls, hop: float = 0.5, grammar=None) -> "Grounder":
        """The bundled ontology's grounder; `grammar`: a TaskGrammar with a transition table of one's own
        (TaskGrammar.from_file), else the bundled table."""
        from rsk.kb.ontology.index import load_graph

        return cls(load_graph(None), grammar, hop=hop)

    def word(self, term: URIRef) -> str:
        return command_word(term, self.ontology) or str(term).rsplit("#", 1)[-1]

    def ground(self, scene: Any) -> Grounded:
        """The sentence for one clip's scene (a rsk.captioner.perception.scene.Scene)."""
        human = float(getattr(scene, "human", 0.5))
        agent_term = HUMAN if human >= 0.5 else ROBOT
        agent = Word(self.word(agent_term), "agent", agent_term, max(human, 1.0 - human))
        obj = self.acted_on(scene)
        if obj is None:  # nothing seen to act on: no measurement of the action (absence of evidence, not
            # evidence of an empty move), so the filter's belief only follows the task grammar
            belief = self.actions.update({a: 1.0 for a in self.actions.states})
        else:
            belief = self.actions.update(self.actions.likelihoods(obj.displacement, obj.surroundings, obj.reach,
                                                                  float(scene.motion)))
        action = max(belief, key=belief.get)
        named = self.namer.name(obj.synsets) if obj is not None else None
        if named is None and action != "empty_move":  # nothing to act on: the manipulator moves empty
            rest = {a: p for a, p in belief.items() if a == "empty_move"}
            action = "empty_move"
            belief_action = sum(rest.values())
        else:
            belief_action = belief[action]
        act_term = RS[self.grammar_class(action)]
        words = [agent, Word(action, "action", act_term, belief_action)]
        if action == "pour":
            substance = RS.Water
            words += [Word(self.word(substance), "substance", substance, 0.5),
                      Word("from", "relation", None, 1.0),
                      Word(named.token, "source", named.term, named.confidence)]
        elif action != "empty_move" and named is not None:
            words.append(Word(named.token, "patient", named.term, named.confidence))
        share = exact = 1.0
        if any(w.role in ("patient", "source") for w in words):
            share, exact = self.acted_share(scene, obj), named.exact
        return Grounded(tuple(words), belief, seen=obj is not None, acted_share=share, exact_share=exact)

    @staticmethod
    def acted_share(scene: Any, obj: Any) -> float:
        """The share of the manipulation perception has seen in the run (each object's focus: motion around
        it, its own moves, the end effector's nearness) that lies on `obj`: where a run handles one object it
        is near 1, where several were handled or sit at the gripper it is split. No parameter: a share."""
        focus = [max(0.0, float(getattr(o, "focus", 0.0))) for o in getattr(scene, "objects", ())]
        total = sum(focus)
        if total <= 0:
            return 1.0 / max(1, len(focus))
        return min(1.0, max(0.0, float(getattr(obj, "focus", 0.0))) / total)

    @staticmethod
    def acted_on(scene: Any):
        """The object this clip's measurements say is being handled: the one that moved most if any
        was carried, else the one the manipulator is most at, else the run's most handled one."""
        objects = list(getattr(scene, "objects", ()))
        if not objects:
            return None

        def evidence(o) -> tuple[float, float, float]:
            moved = _sigmoid(o.displacement, MOVED_SIZES)
            reached = 1.0 - _sigmoid(o.reach, NEAR_SIZES) if math.isfinite(o.reach) else 0.0
            near = 1.0 - (1.0 - reached) * (1.0 - _sigmoid(o.surroundings, ACTIVE_SHARE))
            return (round(moved, 1), round(near, 1), o.focus)

        return max(objects, key=evidence)

    def grammar_class(self, action: str) -> str:
        iri = self.actions.grammar.classes.get(action, "")
        return iri.rsplit("#", 1)[-1] if iri else "NoAction"


@lru_cache(maxsize=1)
def object_synsets() -> tuple[str, ...]:
    """The synsets the bundled ontology names objects by: what perception should look for."""
    return tuple(Grounder.default().namer.synsets)


class GroundedStream:
    """A caption run whose unfamiliar clips are named by the ontology from what perception measured.

    Wraps an `rsk.clip.ClipStream`: a clip that comes with a scene (the captioner measured it because
    the model does not find it familiar, e.g. real camera footage) gets the grounded sentence, a
    WordSense (class and confidence) per word, and the sentence's probability as its confidence, unless
    the model's calibrated confidence in its own sentence (which falls with the clip's unfamiliarity)
    is at least perception's in its decisions, or perception saw nothing to act on (it measured only who
    acts); every other clip keeps the model's words, each linked to the class it names.
    """

    def __init__(self, stream: Any, grammar=None):
        self.stream = stream
        self.grammar = grammar  # the action filter's task grammar (None: the bundled one)
        self.source, self.fps, self.model = stream.source, stream.fps, stream.model
        window = getattr(getattr(stream, "settings", None), "window", None) or 30
        self.step = max(1, window // 2)

    @property
    def frames(self) -> int:
        return int(getattr(self.stream, "frames", 0))

    @property
    def dropped(self) -> int:
        return int(getattr(self.stream, "dropped", 0))

    def __iter__(self):
        yield from ground_clips(self.stream, self.step, self.grammar)

    def close(self) -> None:
        self.stream.close()


def ground_clips(clips: Iterable[Any], step: int | None = 15, grammar=None) -> Iterator[Any]:
    """One run's clip observations named through the ontology (one grounder per run: its action filter
    follows the run); `step`: frames between clips (half the window), the action filter's clock; None:
    half the first clip's frames. `grammar`: the action filter's TaskGrammar (the bundled one if None)."""
    grounder = None
    for clip in clips:
        if grounder is None:
            hop = step or max(1, (clip.end_frame - clip.start_frame + 1) // 2)
            grounder = Grounder.default(hop=hop / (clip.fps or 30.0), grammar=grammar)
        yield ground_observation(clip, grounder)


def ground_observation(clip: Any, grounder: Grounder) -> Any:
    """One clip observation, named by the ontology (see GroundedStream)."""
    import dataclasses

    from rsk.clip import WordSense

    said = grounder.ground(clip.scene) if clip.scene is not None else None
    decoder = clip.sentence_confidence
    # Whose words: the model's where its calibrated confidence is at least perception's in its decisions
    # (what the clip did to the object perception names). The sentence's confidence then also counts how
    # sure perception is that this object is the one acted on (Grounded.acted_share); the choice does not,
    # since on real footage the model's calibration, extrapolated far past the looks it was fitted on,
    # would otherwise win clips it names with fiction (docs/real-video.md).
    if said is None or not said.seen or (decoder is not None and decoder >= said.decisions):
        # the model's own words: familiar clips, unfamiliar ones its calibration still trusts more, and
        # those where perception saw nothing to act on (its sentence would be a guess, not a measurement)
        linker = grounder.linker
        senses = []
        for token, p in zip(clip.tokens, clip.probs):
            term = linker.link(token).term if token not in _RELATIONS else None
            senses.append(WordSense(token, str(term) if term is not None else None, float(p)))
        return dataclasses.replace(clip, words=tuple(senses), named_by="model")
    return dataclasses.replace(
        clip, tokens=tuple(said.tokens), probs=tuple(float(w.confidence) for w in said.words),
        words=tuple(WordSense(w.token, str(w.term) if w.term is not None else None, float(w.confidence))
                    for w in said.words),
        sentence_confidence=float(said.confidence), named_by="perception")


_RELATIONS = {"from", "to", "with", "at"}
