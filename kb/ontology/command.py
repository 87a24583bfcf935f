"""The command language: a caption sentence -> an event with roles and the paper's binary edges.

    cmd = parse("human pour cold_water from glass_cup to centric_bowl")
    cmd.roles[RS.hasSource].term   # rs:GlassCup

Grammar (one sentence, words separated by spaces; M a manipulator word, O/S/C object words):

    none                                  NoAction, no agent
    M none                                NoAction, hasAgent M
    M grasp|release|hold|move O [with S]  hasAgent M, hasPatient O;  M grasps|... O  [O contains S]
    M empty_move  |  M move empty         EmptyMoving, hasAgent M, no patient
    M pour S [from C1] [to C2]            hasAgent/hasPatient/hasSource/hasDestination;
                                          M pours S, S pouredFrom C1, S pouredInto C2
    M point [to|at] O                     Pointing, hasPatient O;  M pointsAt O
    M intend [to] O                       Intending, hasPatient O;  M intends O
    M intend [to] ACTION ...              Intending of that action (any form above after M):
                                          its roles, `intended` = the action; only M intends O

`with S` says what the object holds: the binary edge O rs:contains S, not a role of the event
(rs:contains is a Container -> Substance relation, so an event cannot be its subject).
Manipulator and object words are linked by a `Linker`; action words are grammar words, linked to
the ontology when it has them and to the rs: action classes otherwise.
"""
from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field

from rdflib import DCTERMS, RDF, RDFS, Graph, Literal, URIRef
from rdflib.namespace import XSD

from rsk.errors import ParseError
from rsk.kb.ontology.linking import Link, Linker
from rsk.kb.ontology.terms import RS
from rsk.kb.resources import ONTOLOGY_NS

__all__ = ["Command", "Link", "Linker", "parse", "command_graph", "sentence_graph", "knowledge_terms",
           "command_json", "command_text", "ACTIONS", "PARSE_BASE"]

PARSE_BASE = "urn:rsk:parse/"

# action word -> (event class, binary edge property agent -> patient)
ACTIONS: dict[str, tuple[URIRef, URIRef | None]] = {
    "grasp": (RS.Grasping, RS.grasps),
    "release": (RS.Releasing, RS.releases),
    "hold": (RS.Holding, RS.holds),
    "move": (RS.Moving, RS.moves),
    "pour": (RS.Pouring, RS.pours),
    "point": (RS.Pointing, RS.pointsAt),
    "intend": (RS.Intending, RS.intends),
    "empty_move": (RS.EmptyMoving, None),
    "none": (RS.NoAction, None),
}
RELATIONS = {"from", "to", "with", "at", "empty"}
KEYWORDS = set(ACTIONS) | RELATIONS
_CLOSE_ACTION = 0.8
_UNSAFE = re.compile(r'[<>"{}|\\^`/#?%\x00-\x20]')


@dataclass(frozen=True)
class Command:
    """One parsed sentence: the event (action + roles) and the binary edges between entities."""

    sentence: str
    tokens: tuple[str, ...]
    action: Link
    roles: dict[URIRef, Link]
    edges: tuple[tuple[Link, URIRef, Link], ...]
    intended: Link | None = None  # the action an Intending event is about
    contents: tuple[tuple[Link, Link], ...] = field(default=())  # (container, substance) from `with`

    @property
    def entities(self) -> tuple[Link, ...]:
        """Every entity mention (not actions), in sentence order, each once."""
        seen: dict[str, Link] = {}
        for link in [*self.roles.values(), *(x for s, _, o in self.edges for x in (s, o))]:
            seen.setdefault(link.token, link)
        return tuple(sorted(seen.values(), key=lambda l: self.tokens.index(l.token)))

    @property
    def unknown(self) -> tuple[Link, ...]:
        return tuple(link for link in self.entities if link.term is None)


class _Reader:
    def __init__(self, sentence: str, linker: Linker):
        self.sentence = sentence
        self.words = sentence.split()
        self.pos = 0
        self.linker = linker

    def peek(self) -> str | None:
        return self.words[self.pos] if self.pos < len(self.words) else None

    def fail(self, expected: str) -> ParseError:
        word = self.peek()
        where = f"'{word}'" if word is not None else "(end of sentence)"
        return ParseError(f"word {self.pos + 1} {where}: expected {expected} in {self.sentence!r}")

    def entity(self, expected: str) -> Link:
        word = self.peek()
        if word is None or word in KEYWORDS:
            raise self.fail(expected)
        bad = _UNSAFE.search(word)
        if bad:  # the word becomes part of an IRI (<base>entity/<word>)
            raise ParseError(f"word {self.pos + 1} '{word}': {bad.group()!r} cannot be part of an "
                             f"entity name (use letters, digits and _) in {self.sentence!r}")
        self.pos += 1
        return self.linker.link(word)

    def accept(self, *words: str) -> str | None:
        if self.peek() in words:
            self.pos += 1
            return self.words[self.pos - 1]
        return None

    def action(self) -> tuple[str, Link]:
        word = self.peek()
        if word is None:
            raise self.fail("an action (" + ", ".join(ACTIONS) + ")")
        if word in ACTIONS:
            canonical, score, method = word, 1.0, "exact"
        else:
            scored = sorted(((difflib.SequenceMatcher(None, word, a).ratio(), a) for a in ACTIONS),
                            reverse=True)
            (score, canonical), (second, _) = scored[0], scored[1]
            if score < _CLOSE_ACTION or score == second:  # a typo of no action, or of two
                raise self.fail("an action (" + ", ".join(ACTIONS) + ")")
            score, method = round(score, 4), "close"
        self.pos += 1
        if canonical == "move" and self.accept("empty"):
            canonical = "empty_move"
        return canonical, self._action_link(word, canonical, score, method)

    def _action_link(self, word: str, canonical: str, score: float, method: str) -> Link:
        found = self.linker.link(canonical)
        term = found.term if found.method == "exact" else ACTIONS[canonical][0]
        return Link(word, term, score, method)

    def end(self, expected: str) -> None:
        if self.peek() is not None:
            raise self.fail(expected)


def parse(sentence: str, linker: Linker | None = None) -> Command:
    """Parse one command-language sentence; ParseError names the offending word and position."""
    linker = linker or Linker.default()
    reader = _Reader(sentence.strip().lower(), linker)
    if not reader.words:
        raise ParseError("empty sentence: expected '<manipulator> <action> ...' or 'none'")
    tokens = tuple(reader.words)
    if reader.peek() == "none":
        reader.pos += 1
        action = reader._action_link("none", "none", 1.0, "exact")
        reader.end("nothing after 'none'")
        return Command(reader.sentence, tokens, action, {}, ())
    agent = reader.entity("a manipulator (e.g. human, robot, franka, wam) or 'none'")
    canonical, action = reader.action()
    roles: dict[URIRef, Link] = {RS.hasAgent: agent}
    edges: list[tuple[Link, URIRef, Link]] = []
    contents: list[tuple[Link, Link]] = []
    intended = None
    if canonical == "intend":
        reader.accept("to")
        if reader.peek() in ACTIONS and reader.peek() not in ("none", "intend"):
            inner, intended = reader.action()
            # The intended action has not happened: keep its roles, not its edges, except what
            # the objects hold (`with`), which is true either way.
            inner_roles, _, inner_contents = _arguments(reader, inner, agent)
            roles.update(inner_roles)
            contents.extend(inner_contents)
            target = inner_roles.get(RS.hasPatient)
            if target is not None:
                edges.append((agent, RS.intends, target))
            edges.extend((c, RS.contains, s) for c, s in inner_contents)
            reader.end("the end of the sentence")
            return Command(reader.sentence, tokens, action, roles, tuple(edges), intended,
                           tuple(contents))
    more_roles, edges, contents = _arguments(reader, canonical, agent)
    roles.update(more_roles)
    reader.end("the end of the sentence")
    return Command(reader.sentence, tokens, action, roles, tuple(edges), intended, tuple(contents))


def _arguments(reader: _Reader, canonical: str, agent: Link):
    """Roles, binary edges and contents of the words after the action word."""
    roles: dict[URIRef, Link] = {}
    edges: list[tuple[Link, URIRef, Link]] = []
    contents: list[tuple[Link, Link]] = []
    prop = ACTIONS[canonical][1]
    after = f"after '{reader.words[reader.pos - 1]}'"
    if canonical in ("empty_move", "none"):
        return roles, edges, contents
    if canonical in ("point", "intend"):
        reader.accept("to", "at")
    noun = "a substance" if canonical == "pour" else "an object"
    patient = reader.entity(f"{noun} {after}")
    roles[RS.hasPatient] = patient
    edges.append((agent, prop, patient))
    if canonical == "pour":
        if reader.accept("from"):
            source = reader.entity("a container after 'from'")
            roles[RS.hasSource] = source
            edges.append((patient, RS.pouredFrom, source))
        if reader.accept("to"):
            destination = reader.entity("a container after 'to'")
            roles[RS.hasDestination] = destination
            edges.append((patient, RS.pouredInto, destination))
        reader.end("'from', 'to' or the end of the sentence")
    elif canonical not in ("point", "intend") and reader.accept("with"):
        substance = reader.entity("a substance after 'with'")
        edges.append((patient, RS.contains, substance))
        contents.append((patient, substance))
        reader.end("the end of the sentence after the substance")
    else:
        reader.end("'with' or the end of the sentence" if canonical not in ("point", "intend")
                   else "the end of the sentence")
    return roles, edges, contents


def entity_iri(base: str, link: Link) -> URIRef:
    return URIRef(f"{base}entity/{link.token}")


def command_graph(command: Command, base: str = PARSE_BASE, event: URIRef | None = None) -> Graph:
    """The triples one sentence asserts: event, roles, binary edges, entity types and labels.

    Instance IRIs follow the run scheme: entities `<base>entity/<token>`, the event `<base>event`
    unless given. A close or unknown link adds `rs:linkScore` to the entity, so doubt stays visible.
    """
    graph = Graph()
    graph.bind("rs", ONTOLOGY_NS)
    node = event if event is not None else URIRef(f"{base}event")
    if command.action.term is not None:
        graph.add((node, RDF.type, command.action.term))
    if command.intended is not None and command.intended.term is not None:
        graph.add((node, DCTERMS.subject, command.intended.term))
    for role, link in command.roles.items():
        graph.add((node, role, entity_iri(base, link)))
    for subject, prop, obj in command.edges:
        graph.add((entity_iri(base, subject), prop, entity_iri(base, obj)))
    for link in command.entities:
        iri = entity_iri(base, link)
        graph.add((iri, RDFS.label, Literal(link.token)))
        if link.term is not None:
            graph.add((iri, RDF.type, link.term))
        if link.method != "exact":
            graph.add((iri, RS.linkScore, Literal(link.score, datatype=XSD.double)))
    return graph


def knowledge_terms(command: Command) -> tuple[URIRef, ...]:
    """The ontology terms a sentence mentions (action, intended action, entities), each once."""
    links = [command.action, *([command.intended] if command.intended else []), *command.entities]
    return tuple(dict.fromkeys(link.term for link in links if link.term is not None))


def sentence_graph(command: Command, ontology: Graph | None = None, with_knowledge: bool = False,
                   base: str = PARSE_BASE) -> Graph:
    """The sentence's triples S, and with `with_knowledge` S ∪ G_e1 ∪ ... ∪ G_en (paper eq. 3)."""
    from rsk.kb.ontology.knowledge import entity_triples, load_graph

    graph = command_graph(command, base)
    graph.bind("entity", f"{base}entity/")
    if with_knowledge:
        source = ontology if ontology is not None else load_graph(None)
        for prefix, namespace in source.namespaces():
            graph.bind(prefix, namespace, override=False)
        for term in knowledge_terms(command):
            if (term, None, None) in source:
                for triple in entity_triples(term, source):
                    graph.add(triple)
    return graph


def _link_json(link: Link | None) -> dict | None:
    if link is None:
        return None
    return {"token": link.token, "term": str(link.term) if link.term else None,
            "score": link.score, "method": link.method}


def command_json(command: Command) -> dict:
    """A parsed sentence as plain JSON data (roles and edges by property IRI)."""
    return {
        "sentence": command.sentence,
        "tokens": list(command.tokens),
        "action": _link_json(command.action),
        "intended": _link_json(command.intended),
        "roles": {str(role): _link_json(link) for role, link in command.roles.items()},
        "edges": [{"subject": _link_json(s), "property": str(p), "object": _link_json(o)}
                  for s, p, o in command.edges],
        "unknown": [link.token for link in command.unknown],
    }


def command_text(command: Command, graph: Graph) -> str:
    """For people: each word's link, then the triples in compact form."""
    lines = [command.sentence]
    shown = [command.action, *([command.intended] if command.intended else []), *command.entities]
    names = graph.namespace_manager
    terms = [link.term.n3(names) if link.term else "?" for link in shown]
    width = max(len(link.token) for link in shown)
    term_width = max(len(term) for term in terms)
    for link, term in zip(shown, terms):
        lines.append(f"  {link.token:<{width}}  {term:<{term_width}}  {link.method} {link.score:.2f}")
    lines.append("")
    for triple in sorted(graph, key=lambda t: tuple(str(x) for x in t)):
        lines.append(" ".join(x.n3(names) for x in triple) + " .")
    return "\n".join(lines) + "\n"
