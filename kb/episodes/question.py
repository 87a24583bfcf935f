"""Questions in controlled English over the steps of a dynamic graph, compiled to SPARQL.

    q = compile_question("what did the human pour into the centric_bowl?")
    answer = ask(store, "when did the wam grasp the glass cup?")      # Answer(rows=[...], sparql=...)

Words are the command vocabulary (grasp, hold, move, pour, release, point, their -ed/-ing forms) and
every ontology label (`the glass cup`, `glass_cup`, `the cup`: a class stands for its subclasses too).
Forms (FORMS below): who / what / which, when, from / into, how long, how many times, what is X holding at
T, what happened before / after a step, what is in a container (now, or at T), what will happen next.
A word the ontology does not know raises QuestionError with the closest terms; a sentence of no known
form says which forms there are. Before querying, `ask` looks the question up in the store's step index
(StepIndex: the steps' intervals, each run's last step, each step's event classes and role fillers) and
binds the steps that can answer as VALUES ?step, so a question's cost grows with its answer, not with the
stream; the SPARQL still states every pattern, and answers the same unbound. On a store folder `ask`
does not query the store at all: the index's step table (rsk.kb.episodes.answering) runs the same SPARQL
over one representative step per graph shape and gives the same rows (`ask(..., fast=False)`: the SPARQL).
"""
from __future__ import annotations

import csv
import gc
import io
import json
import re
import weakref
from dataclasses import dataclass, field
from pathlib import Path

from rdflib import URIRef

from rsk.errors import QueryError
from rsk.kb.cachefile import is_iri, is_number, read_json, write_atomic
from rsk.kb.episodes.answering import PREFIXES  # the prefixes and answer values are the step table's too
from rsk.kb.episodes.answering import value as _value
from rsk.kb.rdf import RS_NS

RS = RS_NS
PROV = "http://www.w3.org/ns/prov#"

VERBS = {  # word forms -> action word
    **{w: "grasp" for w in ("grasp", "grasped", "grasping", "grasps", "grab", "grabbed", "pick", "picked")},
    **{w: "hold" for w in ("hold", "held", "holding", "holds")},
    **{w: "move" for w in ("move", "moved", "moving", "moves", "carry", "carried")},
    **{w: "pour" for w in ("pour", "poured", "pouring", "pours")},
    **{w: "release" for w in ("release", "released", "releasing", "releases", "drop", "dropped")},
    **{w: "point" for w in ("point", "pointed", "pointing", "points")},
}
ACTION_CLASS = {"grasp": "Grasping", "hold": "Holding", "move": "Moving", "pour": "Pouring",
                "release": "Releasing", "point": "Pointing"}
IN_HAND = ("Grasping", "Holding", "Moving", "Pouring", "Releasing")
FORMS = (
    "who <verb> <object>?                      who grasped the glass_cup?",
    "what did <agent> <verb>?                  what did the human grasp?",
    "what did <agent> pour into|from <object>? what did the human pour into the centric_bowl?",
    "which container did <agent> pour <substance> from|into?   which container did the wam pour cold_water into?",
    "when did <agent> <verb> <object>?         when did the wam grasp the plastic_bottle?",
    "how long did <agent> <verb> <object>?     how long did the human pour rice?",
    "how many times did <agent> <verb> <object>?",
    "what is|was <agent> holding at <t> s?     what was the human holding at 4.5 s?",
    "what happened before|after <agent> <verb> <object>?   what happened after the human grasped the glass_cup?",
    "what is|was in <container> [now | at <t> s]?          what is in the iron_pot now?",
    "what will <agent> do next? | what happens next?",
)
_FILLER = {"the", "a", "an", "did", "does", "do", "is", "was", "has", "had", "s", "sec", "secs", "second", "seconds"}


class QuestionError(QueryError):
    """A question rsk cannot read: an unknown word (with suggestions) or an unsupported form."""


@dataclass
class Question:
    """A compiled question: its form, the SPARQL, the columns, and what the time index must bind."""

    text: str
    form: str
    sparql: str
    columns: list[str]
    at: float | None = None  # bind ?step to the steps at this time
    last_step: bool = False  # bind ?step to the last step of each run
    scalar: str | None = None  # "count" / "duration": a single number summarises the rows
    match: "Match | None" = None  # what ?step's event must be: the role index binds ?step to the steps that are
    latest: bool = False  # only the latest matching step answers (contents)
    until: float | None = None  # ... the latest that starts by then
    pattern: str | None = None  # what GRAPH ?step must hold (contents, before / after: the step table's query)


@dataclass
class Match:
    """What the event of a step a question asks about must be: one of some classes (None: any), and for
    some roles a filler of one of some classes. The step role index picks the steps that can match, so the
    SPARQL, which states the same, reads only those."""

    types: list[str] | None = None
    roles: dict[str, list[str]] = field(default_factory=dict)  # role local name, or "any" -> classes


@dataclass
class Answer:
    question: Question
    columns: list[str]
    rows: list[list]
    summary: str | None = None
    steps_bound: list[str] = field(default_factory=list)
    path: str = "sparql"  # "index": answered from the step table (rsk.kb.episodes.answering), else by the SPARQL

    @property
    def values(self) -> list[str]:
        """The answers themselves (first column), each once, in order."""
        return list(dict.fromkeys(str(r[0]) for r in self.rows if r and r[0] is not None))

    def table(self) -> str:
        if not self.rows:
            return (self.summary + "\n") if self.summary else "no answer\n"
        widths = [max(len(c), *(len(_cell(r[i])) for r in self.rows)) for i, c in enumerate(self.columns)]
        lines = ["  ".join(c.ljust(w) for c, w in zip(self.columns, widths)).rstrip()]
        lines += ["  ".join(_cell(v).ljust(w) for v, w in zip(r, widths)).rstrip() for r in self.rows]
        if self.summary:
            lines.append(self.summary)
        return "\n".join(lines) + "\n"

    def json(self) -> str:
        return json.dumps({"question": self.question.text, "form": self.question.form, "summary": self.summary,
                           "columns": self.columns, "rows": [dict(zip(self.columns, r)) for r in self.rows]}, indent=1)

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(self.columns)
        w.writerows([[_cell(v) for v in r] for r in self.rows])
        return buf.getvalue()


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.2f}"
    return str(v)


# --- the vocabulary ---------------------------------------------------------------------------------


class _Vocabulary:
    def __init__(self):
        from rsk.kb.ontology.index import Ontology
        from rsk.kb.ontology.linking import Linker

        self.onto = Ontology.load()  # the one hierarchy index (rsk.kb.ontology.index)
        self.linker = Linker.default()

    def below(self, iri: str) -> list[str]:
        """The class and every class told to be under it (subclasses, definitions by intersection)."""
        return sorted({iri, *map(str, self.onto.descendants(URIRef(iri)))})

    def term(self, phrase: str) -> str:
        words = [w for w in phrase.split() if w not in _FILLER]
        token = "_".join(words)
        link = self.linker.link(token)
        if link.term is None or link.method != "exact":
            close = self.suggest(token)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise QuestionError(f"'{phrase.strip()}' is no term of the ontology{hint}")
        return str(link.term)

    def suggest(self, token: str, n: int = 3) -> list[str]:
        import difflib

        from rsk.kb.ontology.linking import normalise

        names = {}
        for key in self.linker._keys:
            names[key.replace(" ", "_")] = key
        return difflib.get_close_matches(normalise(token).replace(" ", "_"), list(names), n=n, cutoff=0.6)


_VOCAB: _Vocabulary | None = None


def vocabulary() -> _Vocabulary:
    global _VOCAB
    if _VOCAB is None:
        _VOCAB = _Vocabulary()
    return _VOCAB


# --- compiling ----------------------------------------------------------------------------------------

_VERB = "(" + "|".join(sorted(VERBS, key=len, reverse=True)) + ")"
_NUM = r"(-?\d+(?:\.\d+)?)"


def _normalise(text: str) -> str:
    t = text.strip().lower().rstrip("?.! ").replace(",", " ")
    t = re.sub(r"(\d) ?(?:s|sec|secs|seconds)\b", r"\1", t)
    t = re.sub(r"\blet go of\b", "released", t)
    t = re.sub(r"\bpick(ed)? up\b", "grasped", t)
    return " ".join(w for w in t.split() if w not in ("the", "a", "an"))


def _values(var: str, iris: list[str]) -> str:
    return f"VALUES ?{var} {{ " + " ".join(f"<{i}>" for i in iris) + " }"


def _class_filter(var: str, phrase: str | None, vocab: _Vocabulary) -> str:
    if not phrase:
        return ""
    # FILTER IN, not VALUES: Oxigraph joins a VALUES block before the patterns that bind ?var, which reads
    # every typed individual of the store (0.1 s an hour of steps); a FILTER tests the one ?var already bound
    classes = ", ".join(f"<{c}>" for c in vocab.below(vocab.term(phrase)))
    return f"?{var} a ?{var}Class . FILTER(?{var}Class IN ({classes})) "


def _event(action: str | None, agent: str | None, obj: str | None, vocab: _Vocabulary, obj_role: str | None = None,
           var: str = "ev", match: Match | None = None) -> str:
    """Triple patterns (inside GRAPH ?step) of an event of `action` by `agent` on `obj` (recorded in `match`)."""
    parts = []
    match = match if match is not None else Match()
    if action:
        parts.append(f"?{var} a rs:{ACTION_CLASS[action]} .")
        match.types = [RS + ACTION_CLASS[action]]
    else:
        parts.append(f"?{var} rs:inStep ?step .")
    if agent:
        parts.append(f"?{var} rs:hasAgent ?agent . " + _class_filter("agent", agent, vocab))
        match.roles["hasAgent"] = vocab.below(vocab.term(agent))
    if obj:
        role = obj_role or ("hasSource" if action == "pour" and _is_container(obj, vocab) else "hasPatient")
        parts.append(f"?{var} rs:{role} ?obj . " + _class_filter("obj", obj, vocab))
        match.roles[role] = vocab.below(vocab.term(obj))
    return " ".join(parts)


def _is_container(phrase: str, vocab: _Vocabulary) -> bool:
    return RS + "Container" in _ancestors(vocab.term(phrase), vocab)


def _ancestors(iri: str, vocab: _Vocabulary) -> set[str]:
    return {iri, *map(str, vocab.onto.ancestors(URIRef(iri)))}


_STEP = "?step a rs:Step ; rs:startSeconds ?start ; rs:endSeconds ?end ."
_CLIPS = "(GROUP_CONCAT(DISTINCT STR(?clip); separator=' ') AS ?clips)"
_CLIP_PATTERN = "OPTIONAL { ?step prov:wasDerivedFrom ?clip }"


def _name(var: str) -> str:
    return f'(REPLACE(STR(?{var}), "^.*[/#]", "") AS ?{var}Name)'


def compile_question(text: str) -> Question:
    """The SPARQL of one question; QuestionError for an unknown word or an unsupported form."""
    vocab = vocabulary()
    q = _normalise(text)
    verb = _VERB
    ent = r"([a-z_][a-z0-9_ ]*?)"

    def m(pattern: str):
        return re.fullmatch(pattern, q)

    def step_select(answer_var: str, where: str, form: str, columns: list[str], **kw) -> Question:
        sparql = (PREFIXES + f"SELECT ?{answer_var}Name ?start ?end ?step {_CLIPS} WHERE {{ {_STEP} "
                  f"GRAPH ?step {{ {where} }} {_CLIP_PATTERN} BIND {_name(answer_var)} }}\n"
                  f"GROUP BY ?{answer_var}Name ?start ?end ?step ORDER BY ?start")
        return Question(text, form, sparql, columns, **kw)

    # what will happen next
    r = m(rf"what (?:will|would) {ent} do next")
    if r or m(r"what (?:will|would) (?:happen|come|be) next|what happens next|what comes next|what is next"):
        agent = r.group(1) if r else None
        flt = ""
        if agent:
            # the agent must be a known term even when no expectation names it
            classes = vocab.below(vocab.term(agent))
            # an expected agent is `<run>entity/<its command word>`: the word says its class even where the
            # agent never acted in the run, so that no graph types it (a WAM expected to start)
            words = sorted({w for c in classes if (w := vocab.onto.command_word(URIRef(c)))})
            by_word = (f"STRAFTER(STR(?a), \"/entity/\") IN ({', '.join(json.dumps(w) for w in words)}) || "
                       if words else "")
            flt = (f"OPTIONAL {{ ?n rs:expectedAgent ?a }} FILTER(!BOUND(?a) || {by_word}"
                   f"EXISTS {{ GRAPH ?g {{ ?a a ?ac }} {_values('ac', classes)} }}) ")
        sparql = (PREFIXES + "SELECT ?command ?probability ?after ?step WHERE { ?step rs:expectedNext ?n ; "
                  "rs:endSeconds ?after . ?n rs:expectedCommand ?command ; rs:confidence ?probability . "
                  f"{flt}}}")
        return Question(text, "next", sparql, ["next step", "probability", "after (s)", "step"], last_step=True)
    # what is X holding at T
    if r := m(rf"what (?:is|was) {ent} holding at {_NUM}"):
        agent, t = r.group(1), float(r.group(2))
        where = (f"?ev a ?act ; rs:hasAgent ?agent . {_class_filter('agent', agent, vocab)}"
                 f"{{ ?ev a rs:Pouring ; rs:hasSource ?held }} UNION {{ ?ev a ?k ; rs:hasPatient ?held "
                 f"{_values('k', [RS + a for a in IN_HAND if a != 'Pouring'])} FILTER NOT EXISTS {{ ?ev a rs:EmptyMoving }} }}")
        return step_select("held", where, "holding at", ["object", "from (s)", "to (s)", "step", "clips"], at=t)
    # what is in C [now | at T]
    if r := m(rf"what (?:is|was) in {ent}(?: now| at {_NUM})?"):
        container, t = r.group(1), (float(r.group(2)) if r.group(2) else None)
        match = Match(None, {"any": vocab.below(vocab.term(container))})
        cflt = _class_filter("c", container, vocab)
        upto = f"FILTER(?start <= {t!r}) " if t is not None else ""
        # the latest step that tells what is in C, and what it tells (a step tells one substance); the
        # substance is ordered before the unbound one a hold without `with` leaves, to pick the row that says it
        pattern = (f"{cflt}{{ ?c rs:contains ?substance }} UNION {{ ?substance rs:pouredInto ?c }} UNION "
                   "{ ?e rs:hasPatient ?c ; a ?k FILTER(?k IN (rs:Holding, rs:Moving)) }")
        # ties (one start, one substance) go to the latest end, then the greatest step IRI: one answer, always
        sparql = (PREFIXES + "SELECT ?substanceName ?start ?end ?step WHERE { "
                  "{ SELECT ?step ?start ?end ?substance WHERE { " + _STEP + " " + upto +
                  f"GRAPH ?step {{ {pattern} }} }} "
                  "ORDER BY DESC(?start) DESC(?substance) DESC(?end) DESC(?step) LIMIT 1 } "
                  "BIND (REPLACE(STR(?substance), \"^.*[/#]\", \"\") AS ?substanceName) }")
        return Question(text, "contents", sparql, ["substance", "from (s)", "to (s)", "step"], match=match,
                        latest=True, until=t, pattern=pattern)
    # what happened before/after A verb X
    if r := m(rf"what happened (before|after) {ent} {verb}(?: at| to)?(?: {ent})?"):
        which, agent, action, obj = r.group(1), r.group(2), VERBS[r.group(3)], r.group(4)
        match = Match()
        ev = _event(action, agent, obj, vocab, match=match)
        link = "?ev rs:directlyFollowedBy ?other" if which == "after" else "?other rs:directlyFollowedBy ?ev"
        graph_of_link = "?step" if which == "after" else "?ostep"
        sparql = (PREFIXES + "SELECT ?text ?ostart ?oend ?ostep WHERE { ?step a rs:Step . "
                  f"GRAPH ?step {{ {ev} }} GRAPH {graph_of_link} {{ {link} }} GRAPH ?ostep {{ ?other rs:inStep ?ostep }} "
                  "?ostep rs:captionText ?text ; rs:startSeconds ?ostart ; rs:endSeconds ?oend } ORDER BY ?ostart")
        return Question(text, which, sparql, ["step", "from (s)", "to (s)", "iri"], match=match, pattern=ev)
    # how many times / how long / when
    for prefix, form in (("how many times", "how many"), ("how often", "how many"), ("how long", "how long"),
                         ("when", "when")):
        if r := m(rf"{prefix} did {ent} {verb}(?: at| to)?(?: {ent})?"):
            agent, action, obj = r.group(1), VERBS[r.group(2)], r.group(3)
            match = Match()
            where = _event(action, agent, obj, vocab, match=match) + " ?ev rs:hasAgent ?who ."
            scalar = {"how many": "count", "how long": "duration"}.get(form)
            return step_select("who", where, form, ["agent", "from (s)", "to (s)", "step", "clips"], scalar=scalar,
                               match=match)
    # pour from / into
    if r := m(rf"(?:which container|what|where|which) did {ent} pour {ent} (from|into|to)(?: what| which container)?") or \
            (r := m(rf"(from|into|to) (?:what|which container) did {ent} pour {ent}")):
        g = r.groups()
        if g[0] in ("from", "into", "to"):
            way, agent, substance = g
        else:
            agent, substance, way = g
        role = "hasSource" if way == "from" else "hasDestination"
        match = Match()
        where = (_event("pour", agent, substance, vocab, obj_role="hasPatient", match=match)
                 + f" ?ev rs:{role} ?container .")
        return step_select("container", where, "from" if way == "from" else "into",
                           ["container", "from (s)", "to (s)", "step", "clips"], match=match)
    if r := m(rf"what did {ent} pour (into|to|from) {ent}"):
        agent, way, container = r.groups()
        role = "hasSource" if way == "from" else "hasDestination"
        match = Match()
        where = (_event("pour", agent, container, vocab, obj_role=role, match=match) + " ?ev rs:hasPatient ?substance .")
        return step_select("substance", where, "what", ["substance", "from (s)", "to (s)", "step", "clips"],
                           match=match)
    # who / what / which
    if r := m(rf"who {verb}(?: at| to)?(?: {ent})?"):
        action, obj = VERBS[r.group(1)], r.group(2)
        match = Match()
        where = _event(action, None, obj, vocab, match=match) + " ?ev rs:hasAgent ?who ."
        return step_select("who", where, "who", ["agent", "from (s)", "to (s)", "step", "clips"], match=match)
    if r := m(rf"(?:what|which \w+) did {ent} {verb}(?: at)?"):
        agent, action = r.group(1), VERBS[r.group(2)]
        match = Match()
        where = _event(action, agent, None, vocab, match=match) + " ?ev rs:hasPatient ?what ."
        return step_select("what", where, "what", ["object", "from (s)", "to (s)", "step", "clips"], match=match)
    # an unknown word, or an unknown form
    for word in q.split():
        if word in VERBS or word in _FILLER or word in {"who", "what", "when", "which", "how", "long", "many", "times",
                                                          "happened", "before", "after", "in", "now", "at", "holding",
                                                          "next", "will", "do", "into", "from", "to", "container",
                                                          "where", "often", "happens", "happen", "comes", "come", "be", "why",
                                                          "are", "were", "does", "can", "could", "should"}:
            continue
        if re.fullmatch(_NUM, word):
            continue
        try:
            vocab.term(word)
        except QuestionError as exc:
            if not any(vocab.linker.link(w).method == "exact" for w in _joined(q, word)):
                raise QuestionError(f"{text.strip()!r}: {exc}") from None
    raise QuestionError(f"{text.strip()!r}: not a question rsk can read; the forms are: "
                        + "; ".join(" ".join(f.split()[:0]) + f.split("  ")[0].strip() for f in FORMS))


def _joined(q: str, word: str) -> list[str]:
    """Multi-word names around `word` (`glass cup` -> glass_cup), to not flag a part of a known name."""
    words = q.split()
    i = words.index(word)
    out = []
    for a in range(max(0, i - 2), i + 1):
        for b in range(i + 1, min(len(words), i + 3) + 1):
            out.append("_".join(words[a:b]))
    return out


# --- answering ----------------------------------------------------------------------------------------


ROLES = ("hasAgent", "hasPatient", "hasSource", "hasDestination")
INDEX_CACHE = "rsk-step-index.json"


class StepRoles:
    """The step role index: each step's event classes and role fillers, and each filler's classes. A
    question's Match names the steps that can answer it (a superset: the SPARQL, bound to them, still
    checks every pattern)."""

    def __init__(self, types: list[tuple[str, str]], roles: list[tuple[str, str, str]],
                 classes: dict[str, list[str]]):
        self.types, self.roles = types, roles
        self.classes = {x: set(cs) for x, cs in classes.items()}
        self.by_type: dict[str, set[str]] = {}
        for step, klass in types:
            self.by_type.setdefault(klass, set()).add(step)
        self.by_role: dict[tuple[str, str], set[str]] = {}
        self.by_entity: dict[str, set[str]] = {}
        for step, role, x in roles:
            self.by_role.setdefault((role, x), set()).add(step)
            self.by_entity.setdefault(x, set()).add(step)

    def steps(self, match: Match) -> set[str] | None:
        """The steps whose event can be what `match` asks for (None: the match asks nothing)."""
        out: set[str] | None = None
        if match.types is not None:
            out = set().union(*(self.by_type.get(t, ()) for t in match.types))
        for role, classes in match.roles.items():
            wanted = set(classes)
            fillers = [x for x, cs in self.classes.items() if cs & wanted]
            if role == "any":  # a container a step tells about is one of its event's role fillers
                found = set().union(*(self.by_entity.get(x, ()) for x in fillers))
            else:
                found = set().union(*(self.by_role.get((role, x), ()) for x in fillers))
            out = found if out is None else out & found
        return out


class StepIndex:
    """What `ask` looks up before it queries: the steps' intervals (a TimeIndex, for `at T`), the last
    step of each run (for `next`), the step role index (for everything that names an action, an agent
    or an object) and, but for an endpoint, the step table the fast path answers from. For a store
    directory also kept in a file inside it, as the clip time index is, valid while the store's data files
    are unchanged. With a table, the file keeps only the table and the last steps: the intervals come from
    the table, the role index (which only the SPARQL path needs) from its shapes when first asked for."""

    # one row per step: its event's classes and role fillers as `a=<class>` / `<role>=<filler>` words (one
    # variable in both branches: an unbound one would make the whole GROUP_CONCAT an error)
    STEPS = f"""SELECT ?step ?a ?b ?i ?run (GROUP_CONCAT(DISTINCT ?r; separator=" ") AS ?said) WHERE {{
      ?step a <{RS}Step> ; <{RS}startSeconds> ?a ; <{RS}endSeconds> ?b ; <{RS}stepIndex> ?i ; <{RS}inRun> ?run .
      OPTIONAL {{ GRAPH ?step {{ ?ev <{RS}inStep> ?step .
        {{ ?ev a ?t BIND(CONCAT("a=", STR(?t)) AS ?r) }}
        UNION {{ ?ev ?role ?x VALUES ?role {{ {" ".join(f"<{RS}{r}>" for r in ROLES)} }}
          BIND(CONCAT(STRAFTER(STR(?role), "#"), "=", STR(?x)) AS ?r) }} }} }}
    }} GROUP BY ?step ?a ?b ?i ?run"""
    CLASSES = f"""SELECT DISTINCT ?x ?c WHERE {{ ?step a <{RS}Step>
      GRAPH ?step {{ ?ev <{RS}inStep> ?step ; ?role ?x . ?x a ?c }} VALUES ?role {{ {" ".join(f"<{RS}{r}>" for r in ROLES)} }} }}"""

    LAST = f"""SELECT ?run (MAX(?i) AS ?last) WHERE {{ ?step a <{RS}Step> ; <{RS}stepIndex> ?i ; <{RS}inRun> ?run }}
      GROUP BY ?run"""
    VERSION = 3  # of the kept file: 2 added the step table, 3 keeps only it (and the last steps) when there is one

    def __init__(self, spans: list[tuple[str, float, float]], last: list[str], roles: StepRoles, table=None):
        from rsk.kb.graph.timeindex import ClipSpan, TimeIndex

        if spans is None:  # from the table
            spans = [(step, a, b) for i, step in enumerate(table.steps) for a, b in table.span_list[i]
                     if isinstance(a, (int, float)) and isinstance(b, (int, float))]
        self.spans = spans
        self.time = TimeIndex([ClipSpan(*x) for x in spans])
        self.start_of = {step: a for step, a, _ in spans}
        self.last = last
        self._roles = roles
        self.table = table  # rsk.kb.episodes.answering.StepTable: what the fast path answers from (None: none)
        self.changes = 0  # the store's change count it was built or loaded at

    @property
    def roles(self) -> StepRoles:
        if self._roles is None:
            self._roles = StepRoles(*self.table.role_index())
        return self._roles

    @classmethod
    def from_store(cls, store, table: bool = True) -> "StepIndex":
        """The index of a store; `table`: with the step table (three queries that read every step's graph;
        the role index is then derived from them), else the role index only (two queries, for an endpoint)."""
        from rsk.kb.episodes.answering import StepTable

        found = StepTable.build(store) if table else None
        if found is not None:
            last = [f"{str(run)[:-len('run')]}step/{int(str(i))}" for run, i in sorted(store.query(cls.LAST).rows)]
            return cls(None, last, StepRoles(*found.role_rows), found)
        spans, latest, types, roles = [], {}, [], []
        for step, a, b, i, run, said in store.query(cls.STEPS).rows:
            step, run = str(step), str(run)
            spans.append((step, float(str(a)), float(str(b))))
            latest[run] = max(latest.get(run, -1), int(str(i)))
            for word in str(said or "").split():
                role, _, x = word.partition("=")
                if role == "a":
                    types.append((step, x))
                else:
                    roles.append((step, role, x))
        classes: dict[str, list[str]] = {}
        for x, c in store.query(cls.CLASSES).rows:
            classes.setdefault(str(x), []).append(str(c))
        last = [f"{run[:-len('run')]}step/{i}" for run, i in sorted(latest.items())]
        return cls(spans, last, StepRoles(types, roles, classes))

    def save(self, path: Path, stamp: str) -> None:
        """Write the index to `path` (atomically, never through a link planted there)."""
        if self.table is not None:
            data = {"table": self.table.to_json()}
        else:
            data = {"table": None, "spans": self.spans, "types": self.roles.types, "roles": self.roles.roles,
                    "classes": {x: sorted(cs) for x, cs in self.roles.classes.items()}}
        write_atomic(path, json.dumps({"version": self.VERSION, "stamp": stamp, "last": self.last, **data}).encode())

    @classmethod
    def load(cls, path: Path, stamp: str) -> "StepIndex | None":
        """The kept index, or None when the file is missing, damaged, forged or of another stamp. The
        store folder may come from someone else and what the file names is written into queries as
        <step>: every step must be an IRI, every time a finite number, every name a string."""
        from rsk.kb.episodes.answering import StepTable

        data = read_json(path)
        if not isinstance(data, dict) or data.get("stamp") != stamp or data.get("version") != cls.VERSION:
            return None
        last = data.get("last")
        if not (isinstance(last, list) and all(map(is_iri, last))):
            return None
        if data.get("table") is not None:
            table = data["table"]
            if not _sound_table(table):
                return None
            try:
                found = StepTable.from_json(table)
                found.shape_store()  # the shapes' lines must parse as what rsk wrote
            except Exception:  # noqa: BLE001 - anything a forged table can raise: rebuilt, never trusted
                return None
            return cls(None, last, None, found)
        spans, types, roles, classes = (data.get(k) for k in ("spans", "types", "roles", "classes"))
        if not (_rows(spans, 3) and _rows(types, 2) and _rows(roles, 3) and isinstance(classes, dict)):
            return None
        if not all(is_iri(step) and is_number(a) and is_number(b) for step, a, b in spans):
            return None
        if not (all(is_iri(step) and isinstance(c, str) for step, c in types)
                and all(is_iri(step) and role in ROLES and isinstance(x, str) for step, role, x in roles)):
            return None
        if not all(isinstance(cs, list) and all(isinstance(c, str) for c in cs) for cs in classes.values()):
            return None
        return cls([tuple(x) for x in spans], last,
                   StepRoles([tuple(x) for x in types], [tuple(x) for x in roles], classes))


def _sound_table(table) -> bool:
    """A step table read back from JSON has the types and the sizes rsk writes (answering.StepTable)."""
    if not isinstance(table, dict):
        return False
    steps, texts, starts, ends, clips = (table.get(k) for k in ("steps", "texts", "starts", "ends", "clips"))
    shape_of, shapes, follows, instep = (table.get(k) for k in ("shape_of", "shapes", "follows", "instep"))
    if not all(isinstance(v, list) for v in (steps, texts, starts, ends, clips, shape_of, shapes, follows, instep)):
        return False
    n = len(steps)
    if not all(len(v) == n for v in (texts, starts, ends, clips, shape_of)):
        return False
    def numbers(rows) -> bool:
        return all(isinstance(r, list) and all(map(is_number, r)) for r in rows)

    return (all(map(is_iri, steps)) and all(isinstance(t, list) and all(isinstance(x, str) for x in t) for t in texts)
            and numbers(starts) and numbers(ends) and all(isinstance(c, str) for c in clips)
            and all(isinstance(k, int) and 0 <= k < len(shapes) for k in shape_of)
            and all(isinstance(x, list) and len(x) == 2 and is_iri(x[0]) and isinstance(x[1], list)
                    and all(isinstance(line, str) and "\n" not in line for line in x[1]) for x in shapes)
            and all(isinstance(x, list) and len(x) == 3 and isinstance(x[0], int) and 0 <= x[0] < n
                    and is_iri(x[1]) and is_iri(x[2]) for x in follows)
            and all(isinstance(x, list) and len(x) == 2 and isinstance(x[0], int) and 0 <= x[0] < n
                    and isinstance(x[1], str) for x in instep))

def _rows(value, width: int) -> bool:
    """A list of lists of `width` items each (a table read back from JSON)."""
    return isinstance(value, list) and all(isinstance(row, list) and len(row) == width for row in value)


# store object -> its StepIndex; kept beside the store, not on it (the Store protocol has no room for it)
_STEP_INDEXES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def forget_step_index(store) -> None:
    """After the store's steps were rewritten: the index of the old ones is rebuilt when next asked."""
    _STEP_INDEXES.pop(store, None)


def store_directory(store) -> Path | None:
    """The folder of an on-disk store (where its step index is kept), else None."""
    directory = Path(store.location) if store.persistent and store.location else None
    return directory if directory is not None and directory.is_dir() else None


def question_index(store) -> StepIndex:
    """The StepIndex of a store, cached per store object while nothing is written through it and, for a
    store directory, in a file inside it, valid while the store's data files are unchanged (a stale one is
    rebuilt, never used). A store that is no endpoint gets the step table too."""
    from rsk.kb.graph.store import is_url
    from rsk.kb.graph.timeindex import store_stamp

    changes = store.changes
    index = _STEP_INDEXES.get(store)
    if index is not None and index.changes == changes:
        return index
    index = None
    directory = store_directory(store)
    cache = stamp = None
    if directory is not None:
        cache, stamp = directory / INDEX_CACHE, store_stamp(directory)
        if stamp is not None:
            index = StepIndex.load(cache, stamp)
    if index is None:
        index = StepIndex.from_store(store, table=not is_url(store.location or ""))
        if cache is not None and stamp is not None and stamp == store_stamp(directory):
            try:
                index.save(cache, stamp)
            except OSError:  # a read-only directory: just no cache
                pass
    index.changes = changes
    _STEP_INDEXES[store] = index
    return index


def step_index(store):
    """The time index of the store's steps."""
    return question_index(store).time


def last_steps(store) -> list[str]:
    """The last step of each run."""
    return question_index(store).last


def step_roles(store) -> StepRoles:
    """The step role index of the store."""
    return question_index(store).roles


LATEST = 32  # a contents question reads the latest steps about its container first
BATCH = 500  # steps bound in one query


def _start_key(row: list) -> float:
    start = row[1] if len(row) > 1 else None
    return start if isinstance(start, (int, float)) else float("inf")


def _full_key(row: list) -> tuple:
    return tuple("" if v is None else str(v) for v in row)


def sort_rows(rows: list[list]) -> list[list]:
    """An answer's rows in their order: by start (the queries' ORDER BY), rows that start together by the whole
    row as text (one order for both paths, and for batches merged back). Sorts by the number first and
    orders only the ties by text, which are few."""
    try:
        keys = [float(r[1]) if type(r[1]) in (float, int) else _start_key(r) for r in rows]
    except IndexError:
        keys = [_start_key(r) for r in rows]
    order = sorted(range(len(rows)), key=keys.__getitem__)
    rows[:] = [rows[i] for i in order]
    keys = [keys[i] for i in order]
    i, n = 0, len(rows)
    while i < n:
        j = i + 1
        while j < n and keys[j] == keys[i]:
            j += 1
        if j - i > 1:
            rows[i:j] = sorted(rows[i:j], key=_full_key)
        i = j
    return rows


def _latest_first(store, steps: set[str], until: float | None = None) -> list[str]:
    starts = question_index(store).start_of
    if until is not None:
        steps = {s for s in steps if starts.get(s, float("-inf")) <= until}
    return sorted(steps, key=lambda s: (-starts.get(s, float("inf")), s))


def _bind_inner(sparql: str, steps: list[str]) -> str:
    """VALUES ?step inside the subquery that picks the latest step (outside it would bind too late)."""
    head = "{ SELECT ?step ?start ?end ?substance WHERE { "
    i = sparql.index(head) + len(head)
    return sparql[:i] + "VALUES ?step { " + " ".join(f"<{s}>" for s in steps) + " } " + sparql[i:]


def ask(store, text: str, fast: bool | None = None) -> Answer:
    """Answer one question over a store that holds steps (see rsk.kb.episodes.episode.with_episodes).

    `fast`: answer from the step table (rsk.kb.episodes.answering; the same rows, in the same order) or
    by the SPARQL over the store (the reference path; `--show-sparql` shows it). None: the table for a
    store folder (whose index is kept beside it), the SPARQL for an endpoint or a store in memory (a file).
    What comes next is always asked by the SPARQL: it reads only the last step of each run."""
    from rsk.kb.graph.timeindex import bind_graphs

    question = compile_question(text)
    if fast is None:
        fast = store_directory(store) is not None
    if fast and not question.last_step:
        index = question_index(store)
        if index.table is not None:
            at_steps = list(dict.fromkeys(index.time.at(question.at))) if question.at is not None else None
            # no cyclic garbage collection while the rows are made: thousands of new lists would start
            # collections that walk the whole index (a million objects on a day), for no garbage
            collecting = gc.isenabled()
            gc.disable()
            try:
                rows = index.table.answer(question, at_steps)
                if rows is not None:
                    sort_rows(rows)
            finally:
                if collecting:
                    gc.enable()
            if rows is not None:
                if at_steps is not None:
                    question.sparql = bind_graphs(question.sparql, at_steps, var="step")
                return _answer(question, rows, at_steps or [], "index")
    sparql = question.sparql
    bound: list[str] = []
    found_rows = None
    if question.at is not None:
        bound = step_index(store).at(question.at)
        sparql = bind_graphs(sparql, bound, var="step")
    elif question.last_step:
        bound = last_steps(store)
        sparql = bind_graphs(sparql, bound, var="step")
    elif question.match is not None and (found := step_roles(store).steps(question.match)) is not None:
        if question.latest:
            ordered = _latest_first(store, found, question.until)
            bound = ordered[:LATEST]
            sparql = _bind_inner(question.sparql, bound)
            found_rows = store.query(sparql).rows
            if len(ordered) > LATEST and not found_rows:  # none of the latest tells: all of them
                bound = ordered
                sparql = _bind_inner(question.sparql, bound)
                found_rows = store.query(sparql).rows
        else:
            bound = sorted(found, key=_clip_order)
            sparql = bind_graphs(sparql, bound, var="step")
    if found_rows is not None:
        rows = [[_value(v) for v in row] for row in found_rows]
    elif len(bound) > BATCH:
        # Oxigraph changes plan for a long VALUES block (at about 1,000 steps it evaluates the patterns
        # unbound and joins after: 12 s instead of 0.35 s); each row groups one step, so batches of steps
        # give the same rows, merged back into the query's order (by the start of the step it answers with)
        found_rows = []
        for i in range(0, len(bound), BATCH):
            found_rows += store.query(bind_graphs(question.sparql, bound[i:i + BATCH], var="step")).rows
        rows = [[_value(v) for v in row] for row in found_rows]
    else:
        rows = [[_value(v) for v in row] for row in store.query(sparql).rows]
    if "clips" in question.columns:
        i = question.columns.index("clips")
        for r in rows:
            r[i] = " ".join(sorted((r[i] or "").split(), key=_clip_order))
    if not question.last_step:
        sort_rows(rows)
    question.sparql = sparql
    return _answer(question, rows, bound, "sparql")


def _answer(question: Question, rows: list[list], bound: list[str], path: str) -> Answer:
    answer = Answer(question, question.columns, rows, steps_bound=bound, path=path)
    if question.scalar == "count":
        answer.summary = f"{len(rows)} time{'s' if len(rows) != 1 else ''}"
    elif question.scalar == "duration":
        answer.summary = f"{sum(r[2] - r[1] for r in rows):.2f} s in all"
    return answer


def _clip_order(iri: str) -> tuple:
    head, _, k = iri.rpartition("/")
    return (head, int(k)) if k.isdigit() else (iri, 0)
