"""The task grammar, read from the ontology: which step may follow which, what the hand does, task types.

    grammar = TaskGrammar.load()          # the bundled ontology and transition table
    grammar.allows("grasp", "hold")        # True: rs:Grasping ⊑ ∀rs:directlyFollowedBy.(rs:Holding ⊔ ...)

Nothing here is a Python table of the task model. The successors of each action class are its OWL axioms
`A ⊑ ∀ rs:directlyFollowedBy.(B ⊔ C ...)`; the hand state before and after a step and the role that names
the held object are the annotations `rs:handBefore`, `rs:handAfter`, `rs:heldVia`; task types are the
classes defined as `rs:Task ⊓ ∃ rs:hasStep.C` (tools/build_ontology.py, section "task model").
How often each successor follows, and how long each step lasts, come from a transition table learned from
training annotations (`transitions.json`, made by tools/learn_transitions.py).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache

from rdflib import OWL, RDF, RDFS, Graph, URIRef
from rdflib.collection import Collection

from rsk.errors import DatasetError, OntologyLoadError
from rsk.kb.ontology.command import ACTIONS
from rsk.kb.ontology.index import Ontology
from rsk.kb.rdf import RS_NS

RS = RS_NS
FREE, HOLDING, ANY, SAME = "free", "holding", "any", "same"
# The action word of a move with an object: rs:ObjectMoving (a move of nothing is rs:EmptyMoving).
OBJECT_MOVE = "move"
UNSEEN = 0.3  # share of a successor's probability spread evenly over every successor the grammar allows


@dataclass(frozen=True)
class TaskType:
    """A task class defined as rs:Task ⊓ ∃rs:hasStep.C for each C in `requires` (action words)."""

    iri: str
    label: str
    requires: frozenset[str]
    parents: frozenset[str] = frozenset()


@dataclass
class TaskGrammar:
    """Action words with their class, successors, hand states; task types; learned statistics."""

    classes: dict[str, str]  # action word -> class IRI (move -> rs:ObjectMoving)
    successors: dict[str, frozenset[str]]  # action word -> action words that may follow
    hand_before: dict[str, str]
    hand_after: dict[str, str]
    held_via: dict[str, str | None]  # action word -> role local name naming the held object
    tasks: list[TaskType] = field(default_factory=list)
    counts: dict[str, dict[str, float]] = field(default_factory=dict)  # phase -> next phase -> count
    durations: dict[str, float] = field(default_factory=dict)  # phase -> mean length in seconds
    spreads: dict[str, float] = field(default_factory=dict)  # phase -> standard deviation of the length, s
    # workcell (agents present, `+`-joined) -> "<phase before> <phase>" -> next phase -> count
    contexts: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    source: str = ""
    cache: dict = field(default_factory=dict, repr=False, compare=False)  # the decoder's matrices of this grammar

    @classmethod
    def load(cls, ontology: Graph | None = None, transitions: dict | None = None) -> "TaskGrammar":
        """The grammar of `ontology` (the bundled one by default) with `transitions` (the bundled table)."""
        if ontology is None:
            from rsk.kb.ontology.index import load_graph

            ontology = load_graph(None)
        if transitions is None:
            from rsk.kb.resources import transitions_resource

            transitions = json.loads(transitions_resource().read_text(encoding="utf-8"))
        return _grammar(ontology, json.dumps(transitions, sort_keys=True))

    @classmethod
    def from_file(cls, path: "str | Path", ontology: Graph | None = None) -> "TaskGrammar":
        """The grammar with the transition table of FILE (what tools/learn_transitions.py -o writes), every
        phase in it checked against the ontology's action classes; DatasetError names what is wrong."""
        table = read_transitions(path)
        grammar = cls.load(ontology, table)
        known = {iri.rsplit("#", 1)[-1] for iri in grammar.classes.values()}

        def check(phase: str, where: str) -> None:
            name = phase.removeprefix("other:").split("/", 1)[0]
            if name not in known or phase.removeprefix("other:") not in (name, f"{name}/poured"):
                raise DatasetError(f"{path}: {where} names the phase {phase!r}, which is no action class of the "
                                   f"ontology (known: {', '.join(sorted(known))}, each optionally /poured)")

        for phase, row in table.get("counts", {}).items():
            check(phase, "counts")
            for nxt in row:
                check(nxt, f"counts[{phase!r}]")
        for name in ("durations", "spreads"):
            for phase in table.get(name, {}):
                check(phase, name)
        return grammar

    # --- the grammar ---------------------------------------------------------------------------------

    def allows(self, before: str, after: str) -> bool:
        """Whether an `after` step may directly follow a `before` step (action words)."""
        return after in self.successors.get(before, frozenset())

    def holds_object(self, action: str) -> bool:
        """Whether the agent holds the step's object during a step of this action."""
        return self.hand_before.get(action) == HOLDING or self.hand_after.get(action) == HOLDING

    def phase(self, action: str, poured: bool = False) -> str:
        """The unit of the learned statistics: the action's class name, `/poured` after a pour."""
        name = self.classes[action].rsplit("#", 1)[-1]
        return f"{name}/poured" if poured and self.holds_object(action) and action != "pour" else name

    def next_phases(self, phase: str, same_agent: bool = True) -> dict[str, float]:
        """P(next phase | phase) from the learned counts, smoothed over what the grammar allows."""
        action = self._action_of(phase)
        out: dict[str, float] = {}
        poured = phase.endswith("/poured") or action == "pour"
        row = self.counts.get(phase, {})
        prefix = "" if same_agent else "other:"
        for nxt in sorted(self.successors.get(action, ())):  # a tie is then broken alike in every run
            if not same_agent and self.hand_before.get(nxt) == HOLDING:
                continue  # another agent cannot go on holding what this one holds
            name = self.phase(nxt, poured and same_agent and self.holds_object(nxt) and action != "release")
            out[name] = row.get(prefix + name, 0.0)
        total = sum(out.values())
        if not out:
            return {}
        # training videos follow one script; what the grammar allows and they never showed keeps a share
        uniform = 1.0 / len(out)
        return {k: (1 - UNSEEN) * (v / total if total else uniform) + UNSEEN * uniform for k, v in out.items()}

    def in_workcell(self, workcell: str, before: str, phase: str) -> dict[str, float] | None:
        """How often each next phase (`other:` for the other agent) followed `phase` after `before` (a phase,
        `other:` when another agent took it, or `^` at the start) in training videos with this workcell's
        agents (`+`-joined words); None where training never showed it."""
        return self.contexts.get(workcell, {}).get(f"{before} {phase}") or None

    def stay(self, phase: str, hop: float) -> float:
        """Probability that the next clip (hop seconds later) is still in this step."""
        mean = self.durations.get(phase, 1.5)
        return min(0.95, max(0.3, 1.0 - hop / max(mean, hop)))

    def _action_of(self, phase: str) -> str:
        name = phase.split("/", 1)[0]
        for word, iri in self.classes.items():
            if iri.rsplit("#", 1)[-1] == name:
                return word
        raise KeyError(phase)

    def task_type(self, actions: set[str]) -> TaskType | None:
        """The most specific task class whose defining steps are all among `actions`."""
        matching = [t for t in self.tasks if t.requires <= actions]
        specific = [t for t in matching if not any(t.iri in o.parents for o in matching if o is not t)]
        return max(specific, key=lambda t: len(t.requires), default=None)


def read_transitions(path: "str | Path") -> dict:
    """A transition table from a JSON file, its shape checked: `counts` phase -> next phase -> a count
    of at least 0; `durations`, `spreads` phase -> seconds; `contexts` workcell -> "<before> <phase>" ->
    next phase -> count. DatasetError (one line: the file and what is wrong) otherwise."""
    from pathlib import Path

    path = Path(path)
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such transition table (write one with tools/learn_transitions.py -o FILE)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: cannot read the transition table ({exc})") from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}:{exc.lineno}: not JSON ({exc.msg}); a transition table is the JSON object "
                           "tools/learn_transitions.py writes") from None
    if not isinstance(table, dict) or not isinstance(table.get("counts"), dict) or not table["counts"]:
        raise DatasetError(f"{path}: a transition table is a JSON object whose \"counts\" maps each phase to the "
                           "phases that followed it, with their counts (tools/learn_transitions.py writes one)")

    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and 0 <= v < float("inf")

    for phase, row in table["counts"].items():
        if not isinstance(row, dict) or not all(number(n) for n in row.values()):
            raise DatasetError(f"{path}: counts[{phase!r}] must map next phases to counts of at least 0")
    for name in ("durations", "spreads"):
        values = table.get(name, {})
        if not isinstance(values, dict) or not all(number(v) for v in values.values()):
            raise DatasetError(f"{path}: {name} must map phases to seconds (numbers of at least 0)")
    contexts = table.get("contexts", {})
    if not isinstance(contexts, dict) or not all(
            isinstance(rows, dict) and all(isinstance(r, dict) and all(number(n) for n in r.values())
                                           for r in rows.values()) for rows in contexts.values()):
        raise DatasetError(f"{path}: contexts must map each workcell to \"<before> <phase>\" -> next phase -> count")
    return table


@lru_cache(maxsize=8)
def _grammar(ontology: Graph, transitions_json: str) -> TaskGrammar:
    transitions = json.loads(transitions_json)
    follows = URIRef(RS + "directlyFollowedBy")
    word_of: dict[URIRef, str] = {}
    for word, (klass, _) in ACTIONS.items():
        word_of[klass] = "move_object" if word == "move" else word
    moving_object = URIRef(RS + "ObjectMoving")
    if (moving_object, RDF.type, OWL.Class) not in ontology:
        raise OntologyLoadError(
            "the ontology has no task model (rs:ObjectMoving, rs:directlyFollowedBy axioms); "
            "use the bundled ontology or one built by tools/build_ontology.py")
    word_of[moving_object] = OBJECT_MOVE
    word_of.pop(URIRef(RS + "Moving"), None)  # a move is either ObjectMoving or EmptyMoving
    word_of = {k: v for k, v in word_of.items() if v != "move_object"}
    classes = {w: str(k) for k, w in word_of.items()}
    successors: dict[str, frozenset[str]] = {}
    before: dict[str, str] = {}
    after: dict[str, str] = {}
    via: dict[str, str | None] = {}
    for klass, word in word_of.items():
        allowed: set[str] = set()
        for restriction in ontology.objects(klass, RDFS.subClassOf):
            if (restriction, OWL.onProperty, follows) not in ontology:
                continue
            filler = ontology.value(restriction, OWL.allValuesFrom)
            members = [filler]
            union = ontology.value(filler, OWL.unionOf) if filler is not None else None
            if union is not None:
                members = list(Collection(ontology, union))
            allowed |= {word_of[m] for m in members if m in word_of}
        successors[word] = frozenset(allowed)
        before[word] = str(ontology.value(klass, URIRef(RS + "handBefore")) or ANY)
        after[word] = str(ontology.value(klass, URIRef(RS + "handAfter")) or SAME)
        role = ontology.value(klass, URIRef(RS + "heldVia"))
        via[word] = str(role).rsplit("#", 1)[-1] if role is not None else None
    if not any(successors.values()):
        raise OntologyLoadError("the ontology states no rs:directlyFollowedBy axioms on its action classes")
    tasks = _task_types(ontology, word_of)
    return TaskGrammar(classes, successors, before, after, via, tasks,
                       counts=transitions.get("counts", {}), durations=transitions.get("durations", {}),
                       spreads=transitions.get("spreads", {}), contexts=transitions.get("contexts", {}),
                       source=transitions.get("source", ""))


def _task_types(ontology: Graph, word_of: dict[URIRef, str]) -> list[TaskType]:
    task = URIRef(RS + "Task")
    has_step = URIRef(RS + "hasStep")
    onto = Ontology.of(ontology)  # the one hierarchy index (rsk.kb.ontology.index)
    out = []
    for klass in set(ontology.subjects(OWL.equivalentClass, None)):
        for expr in ontology.objects(klass, OWL.equivalentClass):
            members_node = ontology.value(expr, OWL.intersectionOf)
            if members_node is None:
                continue
            members = list(Collection(ontology, members_node))
            if task not in members:
                continue
            requires = set()
            for m in members:
                if (m, OWL.onProperty, has_step) in ontology:
                    filler = ontology.value(m, OWL.someValuesFrom)
                    if filler in word_of:
                        requires.add(word_of[filler])
            if requires:
                parents = frozenset(map(str, onto.ancestors(klass)))
                label = str(ontology.value(klass, RDFS.label) or str(klass).rsplit("#", 1)[-1])
                out.append(TaskType(str(klass), label, frozenset(requires), parents))
    return sorted(out, key=lambda t: t.iri)
