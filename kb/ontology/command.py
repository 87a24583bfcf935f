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

What an action means comes from the ontology, not from here: its class is the action class whose
command word (skos:altLabel) it is, the roles it takes and the edges it yields are its signature
(`Ontology.signature`: restrictions and the rs:agentEdge / rs:sourceEdge / rs:destinationEdge
annotations), and the words before a role's filler are the role properties' own words (`from` is
rs:hasSource's, `to` rs:hasDestination's). GRAMMAR below only says which form of words follows each
action word, so adding an action is the ontology plus one entry there (docs/ontology.md).

`with S` says what the object holds: the binary edge O rs:contains S, not a role of the event
(rs:contains is a Container -> Substance relation, so an event cannot be its subject).
Manipulator and object words are linked by a `Linker`; action words are grammar words, whose class
and signature come from the linked ontology when it has them and from the bundled one otherwise.
"""
from __future__ import annotations

import difflib
import re
from collections.abc import Mapping, Set as AbstractSet
from dataclasses import dataclass, field

from rdflib import DCTERMS, RDF, RDFS, Graph, Literal, URIRef
from rdflib.namespace import XSD

from rsk.errors import ParseError
from rsk.kb.ontology.index import ActionSignature, Ontology
from rsk.kb.ontology.linking import Link, Linker
from rsk.kb.ontology.terms import RS
from rsk.kb.resources import ONTOLOGY_NS

__all__ = ["Command", "Link", "Linker", "parse", "command_graph", "sentence_graph", "knowledge_terms",
           "command_json", "command_text", "GRAMMAR", "FORMS", "PARSE_BASE", "signature_of", "ACTIONS",
           "KEYWORDS"]

PARSE_BASE = "urn:rsk:parse/"

# action word -> the form of the words after it (FORMS); the action's class, roles and edges are the
# ontology's. Adding an action: its class and signature in the ontology, and one entry here.
GRAMMAR: dict[str, str] = {
    "grasp": "object", "release": "object", "hold": "object", "move": "object",
    "pour": "substance", "point": "target", "intend": "intention",
    "empty_move": "nothing", "none": "nothing",
}
FORMS = {
    "object": "O [ROLE-WORD X]... [with S]",  # a patient; role words of the roles the action takes
    "substance": "S [ROLE-WORD X]...",  # a poured patient, then e.g. `from C1 to C2`
    "target": "[to|at] O",
    "intention": "[to] O  |  [to] ACTION ...",
    "nothing": "",
}
GRAMMAR_WORDS = {"with", "at", "empty", "to"}  # words of the forms themselves


class _Actions(Mapping):
    """action word -> (event class, agent -> patient edge or None), for every GRAMMAR word, read
    from the bundled ontology's signatures on first use: a table view for code that wants one
    (the parser reads the signatures of the ontology it links against)."""

    _cache: tuple = ((), {})

    def _table(self) -> dict[str, tuple[URIRef, URIRef | None]]:
        key = (tuple(GRAMMAR.items()), Ontology.load())
        if self._cache[0] != key:
            table = {}
            for word, form in GRAMMAR.items():
                sig, _ = signature_of(word)
                table[word] = (sig.action, None if form == "nothing" else sig.agent_edge)
            self._cache = (key, table)
        return self._cache[1]

    def __getitem__(self, word: str) -> tuple[URIRef, URIRef | None]:
        return self._table()[word]

    def __iter__(self):
        return iter(GRAMMAR)

    def __len__(self) -> int:
        return len(GRAMMAR)

    def __contains__(self, word) -> bool:
        return word in GRAMMAR


class _Keywords(AbstractSet):
    """Words that are never entity names: the action words, the forms' words and the role words
    (`from`, `to`) of the bundled ontology."""

    def _words(self) -> set[str]:
        return set(GRAMMAR) | GRAMMAR_WORDS | set(Ontology.load().role_words())

    def __contains__(self, word) -> bool:
        return word in GRAMMAR or word in GRAMMAR_WORDS or word in self._words()

    def __iter__(self):
        return iter(sorted(self._words()))

    def __len__(self) -> int:
        return len(self._words())


ACTIONS = _Actions()
KEYWORDS = _Keywords()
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


def signature_of(word: str, linker: Linker | None = None) -> tuple[ActionSignature, Ontology]:
    """The signature of a grammar's action word, from the linker's ontology when it has that
    action and from the bundled ontology otherwise (with the ontology it came from)."""
    ontologies = [linker.ontology] if linker is not None else []
    ontologies.append(Ontology.load())
    for onto in ontologies:
        action = onto.action_for_word(word)
        sig = onto.signature(action) if action is not None else None
        if sig is not None:
            return sig, onto
    raise ParseError(f"action word {word!r} is in the grammar, but no action class of the ontology has it "
                     "as its command word (skos:altLabel); add the action to the ontology (docs/ontology.md)")


class _Reader:
    def __init__(self, sentence: str, linker: Linker):
        self.sentence = sentence
        self.words = sentence.split()
        self.pos = 0
        self.linker = linker
        self.role_words = dict(linker.ontology.role_words())
        for word, role in Ontology.load().role_words().items():
            self.role_words.setdefault(word, role)
        self.keywords = set(GRAMMAR) | GRAMMAR_WORDS | set(self.role_words)

    def peek(self) -> str | None:
        return self.words[self.pos] if self.pos < len(self.words) else None

    def fail(self, expected: str) -> ParseError:
        word = self.peek()
        where = f"'{word}'" if word is not None else "(end of sentence)"
        return ParseError(f"word {self.pos + 1} {where}: expected {expected} in {self.sentence!r}")

    def entity(self, expected: str) -> Link:
        word = self.peek()
        if word is None or word in self.keywords:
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

    def action(self) -> tuple[str, Link, ActionSignature, Ontology]:
        word = self.peek()
        if word is None:
            raise self.fail("an action (" + ", ".join(GRAMMAR) + ")")
        if word in GRAMMAR:
            canonical, score, method = word, 1.0, "exact"
        else:
            scored = sorted(((difflib.SequenceMatcher(None, word, a).ratio(), a) for a in GRAMMAR),
                            reverse=True)
            (score, canonical), (second, _) = scored[0], scored[1]
            if score < _CLOSE_ACTION or score == second:  # a typo of no action, or of two
                raise self.fail("an action (" + ", ".join(GRAMMAR) + ")")
            score, method = round(score, 4), "close"
        self.pos += 1
        if canonical == "move" and self.accept("empty"):
            canonical = "empty_move"
        sig, onto = signature_of(canonical, self.linker)
        return canonical, Link(word, sig.action, score, method), sig, onto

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
        sig, _ = signature_of("none", linker)
        reader.end("nothing after 'none'")
        return Command(reader.sentence, tokens, Link("none", sig.action, 1.0, "exact"), {}, ())
    agent = reader.entity("a manipulator (e.g. human, robot, franka, wam) or 'none'")
    canonical, action, sig, onto = reader.action()
    roles: dict[URIRef, Link] = {RS.hasAgent: agent}
    edges: list[tuple[Link, URIRef, Link]] = []
    contents: list[tuple[Link, Link]] = []
    intended = None
    if GRAMMAR[canonical] == "intention":
        reader.accept("to")
        if reader.peek() in GRAMMAR and GRAMMAR[reader.peek()] not in ("intention",) \
                and reader.peek() != "none":
            inner, intended, inner_sig, inner_onto = reader.action()
            # The intended action has not happened: keep its roles, not its edges, except what
            # the objects hold (`with`), which is true either way.
            inner_roles, _, inner_contents = _arguments(reader, inner, inner_sig, inner_onto, agent)
            roles.update(inner_roles)
            contents.extend(inner_contents)
            target = inner_roles.get(RS.hasPatient)
            if target is not None and sig.agent_edge is not None:
                edges.append((agent, sig.agent_edge, target))
            edges.extend((c, RS.contains, s) for c, s in inner_contents)
            reader.end("the end of the sentence")
            return Command(reader.sentence, tokens, action, roles, tuple(edges), intended,
                           tuple(contents))
    more_roles, edges, contents = _arguments(reader, canonical, sig, onto, agent)
    roles.update(more_roles)
    reader.end("the end of the sentence")
    return Command(reader.sentence, tokens, action, roles, tuple(edges), intended, tuple(contents))


def _noun(onto: Ontology, cls: URIRef | None) -> str:
    """`a container`, `an object`: the label of a role's filler class, with its article."""
    label = onto.label(cls) if cls is not None else None
    label = label or "something"
    return label if label == "something" else ("an " if label[0] in "aeiou" else "a ") + label


def _arguments(reader: _Reader, canonical: str, sig: ActionSignature, onto: Ontology, agent: Link):
    """Roles, binary edges and contents of the words after the action word."""
    roles: dict[URIRef, Link] = {}
    edges: list[tuple[Link, URIRef, Link]] = []
    contents: list[tuple[Link, Link]] = []
    form = GRAMMAR[canonical]
    after = f"after '{reader.words[reader.pos - 1]}'"
    if form == "nothing":
        return roles, edges, contents
    if form in ("target", "intention"):
        reader.accept("to", "at")
    noun = "a substance" if form == "substance" else "an object"
    patient = reader.entity(f"{noun} {after}")
    roles[RS.hasPatient] = patient
    if sig.agent_edge is not None:
        edges.append((agent, sig.agent_edge, patient))
    # role words the action takes (pour: `from`, `to`), each at most once, in the roles' order
    required = dict(sig.required)
    words = [(w, r) for r in sig.roles if r not in (RS.hasAgent, RS.hasPatient)
             for w, role in reader.role_words.items() if role == r] if form in ("object", "substance") else []
    position = 0
    while True:
        word = reader.peek()
        found = next((i for i, (w, _) in enumerate(words) if w == word and i >= position), None)
        if found is None:
            break
        reader.pos += 1
        role = words[found][1]
        position = found + 1
        filler = reader.entity(f"{_noun(onto, required.get(role))} after '{word}'")
        roles[role] = filler
        edge = sig.edge_for(role)
        if edge is not None:
            edges.append((patient, edge, filler))
    options = [f"'{w}'" for w, _ in words] + (["'with'"] if form == "object" else [])
    if form == "object" and reader.accept("with"):
        substance = reader.entity("a substance after 'with'")
        edges.append((patient, RS.contains, substance))
        contents.append((patient, substance))
        reader.end("the end of the sentence after the substance")
    else:
        reader.end(", ".join(options) + " or the end of the sentence" if options else "the end of the sentence")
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
