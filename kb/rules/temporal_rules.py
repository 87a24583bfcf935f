"""The commonsense rules of shapes/commonsense.ttl, evaluated in one pass over time-ordered clips.

    state = RuleState(OntologyIndex(graph), templates)
    for event in events_in_time_order: results += state.check(event)

pySHACL evaluates a `sh:sparql` constraint once per focus node (about 7 ms each), and each of these
rules looks back over the whole stream. Here the look-back is kept as state (per agent and object:
the last grasp or hold, the last grasp, the last release; per agent: what it holds), so a clip costs
O(1) whatever the length of the stream. The SHACL-SPARQL shapes stay the source of truth: a rule is
used only when the loaded shape's query is, word for word, the one this module implements
(`RULE_QUERIES`); any other `sh:sparql` shape goes to a standard engine. The tests check that this
pass and pySHACL give the same results on the same graphs.
"""
from __future__ import annotations

import hashlib
import re
from collections import defaultdict
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import product
from typing import Iterable, Mapping

from rdflib import OWL, RDF, RDFS, Graph, URIRef
from rdflib.term import Node

RS = "https://w3id.org/rsk/onto#"
RSH = "https://w3id.org/rsk/shapes#"


def _rs(name: str) -> URIRef:
    return URIRef(RS + name)


GRASPING, RELEASING, POURING, HOLDING = (_rs(n) for n in ("Grasping", "Releasing", "Pouring", "Holding"))
HAS_AGENT, HAS_PATIENT, HAS_SOURCE, HAS_DESTINATION = (
    _rs(n) for n in ("hasAgent", "hasPatient", "hasSource", "hasDestination")
)
IS_GRASPABLE_BY = _rs("isGraspableBy")
HAS_TEMPERATURE, HAS_MATERIAL = _rs("hasTemperature"), _rs("hasMaterial")
CAN_WITHSTAND = _rs("canWithstandTemperature")

CAPACITY = re.compile(r"\?capacityClass\s*=\s*rs:(\w+)\s*,\s*(\d+)")


def normalise_query(text: str) -> str:
    """A query with its whitespace collapsed and the capacity table blanked (the table is data)."""
    return CAPACITY.sub("?capacityClass = rs:_, _", " ".join(text.split()))


def rule_digest(select: str, targets: Iterable[Node]) -> str:
    """What a rule's meaning depends on: its query (less the capacity table) and its targets."""
    text = normalise_query(select) + " TARGETS " + " ".join(sorted(str(t) for t in targets))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# The shapes this module implements, by shape IRI, with the digest of the query it was written
# (and tested) against. tests/kb/rules/test_commonsense_rules.py fails when the bundled shapes drift.
RULE_QUERIES = {
    RSH + "PourSourceGraspedShape": "5b73c0735b7c8026",
    RSH + "PourSourceNotReleasedShape": "ce5dff890511361e",
    RSH + "ReleaseAfterGraspShape": "2f4a7ec6f82a7e1a",
    RSH + "HoldAfterGraspShape": "3250d7e723f18d42",
    RSH + "HandCapacityShape": "b0a3bb92ad8f0826",
    RSH + "PourTemperatureShape": "c15bc91b973781b8",
    RSH + "GraspableShape": "3eba7fbc5c5739f3",
}


def local(node: Node | None) -> str:
    """The last segment of an IRI, as the shapes' REPLACE(STR(?x), "^.*[/#]", "") gives."""
    return re.sub(r"^.*[/#]", "", str(node)) if node is not None else ""


@dataclass(frozen=True)
class Template:
    """One recognised rule: its shape, severity, message template and (capacity) parameters."""

    shape: URIRef
    constraint: Node
    severity: URIRef
    message: str
    capacity: tuple[tuple[URIRef, int], ...] = ()

    def render(self, bindings: Mapping[str, object], this: Node) -> str:
        text = self.message.replace("{$this}", str(this)).replace("{?this}", str(this))
        return re.sub(r"\{[?$](\w+)\}", lambda m: str(bindings.get(m.group(1), m.group(0))), text)


@dataclass(frozen=True)
class RuleResult:
    shape: URIRef
    constraint: Node
    severity: URIRef
    focus: Node
    message: str
    entities: tuple[str, ...]


@dataclass
class Event:
    """What the rules need of one event: its clip order, direct types and role fillers."""

    node: Node
    index: int | None
    types: frozenset[Node]
    agents: tuple[Node, ...] = ()
    patients: tuple[Node, ...] = ()
    sources: tuple[Node, ...] = ()
    destinations: tuple[Node, ...] = ()
    entity_types: Mapping[Node, frozenset[Node]] = field(default_factory=dict)


def recognised_rules(shapes: Graph) -> dict[URIRef, Template]:
    """The shapes in `shapes` that this module implements exactly, by shape IRI."""
    sh = "http://www.w3.org/ns/shacl#"
    found: dict[URIRef, Template] = {}
    for shape_iri, digest in RULE_QUERIES.items():
        shape = URIRef(shape_iri)
        constraints = list(shapes.objects(shape, URIRef(sh + "sparql")))
        if len(constraints) != 1:
            continue
        constraint = constraints[0]
        select = shapes.value(constraint, URIRef(sh + "select"))
        targets = list(shapes.objects(shape, URIRef(sh + "targetClass")))
        others = [p for p in ("targetNode", "targetSubjectsOf", "targetObjectsOf", "target")
                  if shapes.value(shape, URIRef(sh + p)) is not None]
        if select is None or others or rule_digest(str(select), targets) != digest:
            continue
        if shapes.value(shape, URIRef(sh + "deactivated")) is not None:
            continue
        severity = (shapes.value(shape, URIRef(sh + "severity"))
                    or shapes.value(constraint, URIRef(sh + "severity")) or URIRef(sh + "Violation"))
        message = shapes.value(constraint, URIRef(sh + "message"))
        capacity = tuple((_rs(name), int(n)) for name, n in CAPACITY.findall(str(select)))
        found[shape] = Template(shape, constraint, severity, str(message or ""), capacity)
    return found


class OntologyIndex:
    """Class-level ontology knowledge the rules read, computed once per class and cached.

    Reads a graph prepared by rsk.kb.shacl.prepare (defined classes' intersection members stated
    as superclasses), so `supers(C)` (rdfs:subClassOf*, C included) is the shapes' path too.
    """

    def __init__(self, graph: Graph):
        self.graph = graph
        self.supers = lru_cache(maxsize=None)(self._supers)
        self.restrictions = lru_cache(maxsize=None)(self._restrictions)
        self.withstands = lru_cache(maxsize=None)(self._withstands)

    def is_class(self, node: Node) -> bool:
        return (node, RDF.type, OWL.Class) in self.graph

    def _supers(self, cls: Node) -> frozenset[Node]:
        return frozenset(self.graph.transitive_objects(cls, RDFS.subClassOf))

    def _restrictions(self, cls: Node, prop: URIRef) -> frozenset[Node]:
        g = self.graph
        return frozenset(
            filler
            for x in self.supers(cls)
            if (x, OWL.onProperty, prop) in g
            for filler in g.objects(x, OWL.someValuesFrom)
        )

    def _withstands(self, cls: Node) -> frozenset[Node]:
        direct = set(self.restrictions(cls, CAN_WITHSTAND))
        for material in self.restrictions(cls, HAS_MATERIAL):
            direct |= self.restrictions(material, CAN_WITHSTAND)
        return frozenset(direct)


@dataclass
class _Pair:
    last_any: int | None = None  # last grasp or hold
    last_grasp: int | None = None
    last_release: int | None = None


class RuleState:
    """The per-run state of the temporal rules; `check` one event at a time, in clip order."""

    def __init__(self, index: OntologyIndex, templates: Mapping[URIRef, Template]):
        self.index = index
        self.templates = dict(templates)
        self.pairs: dict[tuple[Node, Node], _Pair] = defaultdict(_Pair)
        self.held: dict[Node, set[Node]] = defaultdict(set)

    def _emit(self, out: list[RuleResult], name: str, event: Event, entities: Iterable[Node],
              **bindings: object) -> None:
        template = self.templates.get(URIRef(RSH + name))
        if template is None:
            return
        message = template.render(bindings, event.node)
        out.append(RuleResult(template.shape, template.constraint, template.severity, event.node,
                              message, tuple(local(e) for e in entities)))

    def check(self, event: Event) -> list[RuleResult]:
        out: list[RuleResult] = []
        self._static(event, out)
        if event.index is not None:
            self._temporal(event, out)
        return out

    def _names(self, nodes: tuple[Node, ...], default: str) -> list[tuple[Node | None, str]]:
        return [(n, local(n)) for n in nodes] or [(None, default)]

    def _temporal(self, event: Event, out: list[RuleResult]) -> None:
        k, types = event.index, event.types
        if POURING in types:
            for (agent, source), (patient, patient_name) in product(
                product(event.agents, event.sources), self._names(event.patients, "something")
            ):
                pair = self.pairs.get((agent, source))
                names = dict(agentName=local(agent), patientName=patient_name, sourceName=local(source))
                entities = [agent, patient, source] if patient is not None else [agent, source]
                if pair is None or pair.last_any is None:
                    self._emit(out, "PourSourceGraspedShape", event, entities, **names)
                elif pair.last_release is not None and pair.last_release > pair.last_any:
                    self._emit(out, "PourSourceNotReleasedShape", event, entities,
                               releaseIndex=pair.last_release, **names)
        for kind, name in ((RELEASING, "ReleaseAfterGraspShape"), (HOLDING, "HoldAfterGraspShape")):
            if kind in types:
                for agent, obj in product(event.agents, event.patients):
                    pair = self.pairs.get((agent, obj))
                    grasped = pair is not None and pair.last_grasp is not None and (
                        pair.last_release is None or pair.last_release < pair.last_grasp
                    )
                    continued = kind == RELEASING and pair is not None and pair.last_release == k - 1
                    if not grasped and not continued:
                        self._emit(out, name, event, [agent, obj],
                                   agentName=local(agent), objectName=local(obj))
        # update the state with this clip, then count what each agent holds now
        takes = GRASPING in types or HOLDING in types
        for agent, obj in product(event.agents, event.patients):
            pair = self.pairs[(agent, obj)]
            if takes:
                pair.last_any = k
                self.held[agent].add(obj)
            if GRASPING in types:
                pair.last_grasp = k
        if RELEASING in types and not takes:
            for agent, obj in product(event.agents, event.patients):
                self.pairs[(agent, obj)].last_release = k
                self.held[agent].discard(obj)
        template = self.templates.get(URIRef(RSH + "HandCapacityShape"))
        if template is not None and self._targets(event, (GRASPING, HOLDING)):
            for agent in event.agents:
                held = self.held.get(agent, set())
                supers = set().union(*(self.index.supers(t) for t in event.entity_types.get(agent, ())))
                for cls, capacity in template.capacity:
                    if cls in supers and len(held) > capacity:
                        self._emit(out, "HandCapacityShape", event, [agent, *sorted(held)],
                                   agentName=local(agent), className=local(cls),
                                   capacity=capacity, count=len(held))

    def _targets(self, event: Event, classes: tuple[URIRef, ...]) -> bool:
        """Whether the event is a SHACL instance (rdf:type/rdfs:subClassOf*) of one of `classes`."""
        return any(c in self.index.supers(t) for t in event.types for c in classes)

    def _classes(self, event: Event, node: Node) -> list[Node]:
        return [t for t in event.entity_types.get(node, ()) if self.index.is_class(t)]

    def _static(self, event: Event, out: list[RuleResult]) -> None:
        idx = self.index
        if self._targets(event, (POURING,)) and event.destinations and event.patients:
            agents = self._names(event.agents, "someone")
            seen_t: set[tuple] = set()
            for patient, dest in product(event.patients, event.destinations):
                for pcls, dcls in product(self._classes(event, patient), self._classes(event, dest)):
                    withstood = idx.withstands(dcls)
                    if withstood:
                        for temp in idx.restrictions(pcls, HAS_TEMPERATURE):
                            if not withstood & idx.supers(temp):
                                for agent, agent_name in agents:
                                    key = (agent_name, patient, dest, temp)
                                    if key not in seen_t:
                                        seen_t.add(key)
                                        self._emit(out, "PourTemperatureShape", event,
                                                   [e for e in (agent, patient, dest) if e is not None],
                                                   agentName=agent_name, patientName=local(patient),
                                                   destinationName=local(dest),
                                                   temperatureName=local(temp))
        if self._targets(event, (GRASPING,)):
            for agent, obj in product(event.agents, event.patients):
                graspers = set().union(*(idx.restrictions(t, IS_GRASPABLE_BY)
                                         for t in event.entity_types.get(obj, ())))
                if not graspers:
                    continue
                kinds = set().union(*(idx.supers(t) for t in event.entity_types.get(agent, ())))
                if not graspers & kinds:
                    self._emit(out, "GraspableShape", event, [agent, obj],
                               agentName=local(agent), objectName=local(obj))
