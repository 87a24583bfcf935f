"""Questions in controlled English over the steps of a dynamic graph, compiled to SPARQL.

    q = compile_question("what did the human pour into the centric_bowl?")
    answer = ask(store, "when did the wam grasp the glass cup?")      # Answer(rows=[...], sparql=...)

Words are the command vocabulary (grasp, hold, move, pour, release, point, their -ed/-ing forms) and
every ontology label (`the glass cup`, `glass_cup`, `the cup`: a class stands for its subclasses too).
Forms (FORMS below): who / what / which, when, from / into, how long, how many times, what is X holding at
T, what happened before / after a step, what is in a container (now, or at T), what will happen next.
A word the ontology does not know raises QuestionError with the closest terms; a sentence of no known
form says which forms there are. Time questions select their steps with the step time index, then
bind them as VALUES, so their cost grows with the window, not with the stream.
"""
from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field

from rsk.errors import QueryError
from rsk.kb.rdf import RS_NS

RS = RS_NS
PROV = "http://www.w3.org/ns/prov#"
PREFIXES = f"PREFIX rs: <{RS}>\nPREFIX prov: <{PROV}>\nPREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n"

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


@dataclass
class Answer:
    question: Question
    columns: list[str]
    rows: list[list]
    summary: str | None = None
    steps_bound: list[str] = field(default_factory=list)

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
        from rdflib import RDFS, URIRef

        from rsk.kb.ontology.knowledge import load_graph
        from rsk.kb.ontology.linking import Linker

        self.graph = load_graph(None)
        self.linker = Linker.default()
        self._subs: dict[str, set[str]] = {}
        for s, o in self.graph.subject_objects(RDFS.subClassOf):
            if isinstance(o, URIRef) and isinstance(s, URIRef):
                self._subs.setdefault(str(o), set()).add(str(s))
        self._equiv_parents()

    def _equiv_parents(self) -> None:
        from rdflib import OWL, URIRef
        from rdflib.collection import Collection

        for c, expr in self.graph.subject_objects(OWL.equivalentClass):
            node = self.graph.value(expr, OWL.intersectionOf)
            if node is None or not isinstance(c, URIRef):
                continue
            for m in Collection(self.graph, node):
                if isinstance(m, URIRef):
                    self._subs.setdefault(str(m), set()).add(str(c))

    def below(self, iri: str) -> list[str]:
        out, todo = {iri}, [iri]
        while todo:
            for s in self._subs.get(todo.pop(), ()):
                if s not in out:
                    out.add(s)
                    todo.append(s)
        return sorted(out)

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
    return f"?{var} a ?{var}Class . " + _values(f"{var}Class", vocab.below(vocab.term(phrase))) + " "


def _event(action: str | None, agent: str | None, obj: str | None, vocab: _Vocabulary, obj_role: str | None = None,
           var: str = "ev") -> str:
    """Triple patterns (inside GRAPH ?step) of an event of `action` by `agent` on `obj`."""
    parts = []
    if action:
        parts.append(f"?{var} a rs:{ACTION_CLASS[action]} .")
    else:
        parts.append(f"?{var} rs:inStep ?step .")
    if agent:
        parts.append(f"?{var} rs:hasAgent ?agent . " + _class_filter("agent", agent, vocab))
    if obj:
        role = obj_role or ("hasSource" if action == "pour" and _is_container(obj, vocab) else "hasPatient")
        parts.append(f"?{var} rs:{role} ?obj . " + _class_filter("obj", obj, vocab))
    return " ".join(parts)


def _is_container(phrase: str, vocab: _Vocabulary) -> bool:
    return RS + "Container" in _ancestors(vocab.term(phrase), vocab)


def _ancestors(iri: str, vocab: _Vocabulary) -> set[str]:
    from rdflib import RDFS, URIRef

    return {str(x) for x in vocab.graph.transitive_objects(URIRef(iri), RDFS.subClassOf)}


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
            flt = f"OPTIONAL {{ ?n rs:expectedAgent ?a }} FILTER(!BOUND(?a) || EXISTS {{ GRAPH ?g {{ ?a a ?ac }} {_values('ac', vocab.below(vocab.term(agent)))} }}) "
            # the agent must be a known term even when no expectation names it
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
        cflt = _class_filter("c", container, vocab)
        upto = f"FILTER(?start <= {t!r}) " if t is not None else ""
        sparql = (PREFIXES + "SELECT ?substanceName ?start ?end ?step WHERE { "
                  "{ SELECT ?step ?start ?end WHERE { " + _STEP + " " + upto +
                  f"GRAPH ?step {{ ?c a ?any . {cflt}{{ ?c rs:contains ?x }} UNION {{ ?x rs:pouredInto ?c }} UNION "
                  "{ ?e rs:hasPatient ?c ; a ?k VALUES ?k { rs:Holding rs:Moving } } } } ORDER BY DESC(?start) LIMIT 1 } "
                  f"OPTIONAL {{ GRAPH ?step {{ ?c2 a ?any2 . {_class_filter('c2', container, vocab)}"
                  "{ ?c2 rs:contains ?substance } UNION { ?substance rs:pouredInto ?c2 } } } "
                  "BIND (REPLACE(STR(?substance), \"^.*[/#]\", \"\") AS ?substanceName) }")
        return Question(text, "contents", sparql, ["substance", "from (s)", "to (s)", "step"])
    # what happened before/after A verb X
    if r := m(rf"what happened (before|after) {ent} {verb}(?: at| to)?(?: {ent})?"):
        which, agent, action, obj = r.group(1), r.group(2), VERBS[r.group(3)], r.group(4)
        ev = _event(action, agent, obj, vocab)
        link = "?ev rs:directlyFollowedBy ?other" if which == "after" else "?other rs:directlyFollowedBy ?ev"
        graph_of_link = "?step" if which == "after" else "?ostep"
        sparql = (PREFIXES + "SELECT ?text ?ostart ?oend ?ostep WHERE { ?step a rs:Step . "
                  f"GRAPH ?step {{ {ev} }} GRAPH {graph_of_link} {{ {link} }} GRAPH ?ostep {{ ?other rs:inStep ?ostep }} "
                  "?ostep rs:captionText ?text ; rs:startSeconds ?ostart ; rs:endSeconds ?oend } ORDER BY ?ostart")
        return Question(text, which, sparql, ["step", "from (s)", "to (s)", "iri"])
    # how many times / how long / when
    for prefix, form in (("how many times", "how many"), ("how often", "how many"), ("how long", "how long"),
                         ("when", "when")):
        if r := m(rf"{prefix} did {ent} {verb}(?: at| to)?(?: {ent})?"):
            agent, action, obj = r.group(1), VERBS[r.group(2)], r.group(3)
            where = _event(action, agent, obj, vocab) + " ?ev rs:hasAgent ?who ."
            scalar = {"how many": "count", "how long": "duration"}.get(form)
            return step_select("who", where, form, ["agent", "from (s)", "to (s)", "step", "clips"], scalar=scalar)
    # pour from / into
    if r := m(rf"(?:which container|what|where|which) did {ent} pour {ent} (from|into|to)(?: what| which container)?") or \
            (r := m(rf"(from|into|to) (?:what|which container) did {ent} pour {ent}")):
        g = r.groups()
        if g[0] in ("from", "into", "to"):
            way, agent, substance = g
        else:
            agent, substance, way = g
        role = "hasSource" if way == "from" else "hasDestination"
        where = (_event("pour", agent, substance, vocab, obj_role="hasPatient") + f" ?ev rs:{role} ?container .")
        return step_select("container", where, "from" if way == "from" else "into",
                           ["container", "from (s)", "to (s)", "step", "clips"])
    if r := m(rf"what did {ent} pour (into|to|from) {ent}"):
        agent, way, container = r.groups()
        role = "hasSource" if way == "from" else "hasDestination"
        where = (_event("pour", agent, container, vocab, obj_role=role) + " ?ev rs:hasPatient ?substance .")
        return step_select("substance", where, "what", ["substance", "from (s)", "to (s)", "step", "clips"])
    # who / what / which
    if r := m(rf"who {verb}(?: at| to)?(?: {ent})?"):
        action, obj = VERBS[r.group(1)], r.group(2)
        where = _event(action, None, obj, vocab) + " ?ev rs:hasAgent ?who ."
        return step_select("who", where, "who", ["agent", "from (s)", "to (s)", "step", "clips"])
    if r := m(rf"(?:what|which \w+) did {ent} {verb}(?: at)?"):
        agent, action = r.group(1), VERBS[r.group(2)]
        where = _event(action, agent, None, vocab) + " ?ev rs:hasPatient ?what ."
        return step_select("what", where, "what", ["object", "from (s)", "to (s)", "step", "clips"])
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


def step_index(store):
    """The time index of the store's steps (built once per store object)."""
    from rsk.kb.graph.timeindex import ClipSpan, TimeIndex

    index = getattr(store, "_rsk_step_index", None)
    if index is None:
        rows = store.query(f"SELECT ?s ?a ?b WHERE {{ ?s a <{RS}Step> ; <{RS}startSeconds> ?a ; <{RS}endSeconds> ?b }}").rows
        index = TimeIndex([ClipSpan(str(s), float(str(a)), float(str(b))) for s, a, b in rows])
        store._rsk_step_index = index  # type: ignore[attr-defined]
    return index


def last_steps(store) -> list[str]:
    rows = getattr(store, "_rsk_last_steps", None)
    if rows is None:
        found = store.query(f"""SELECT ?run (MAX(?i) AS ?m) WHERE {{ ?s a <{RS}Step> ; <{RS}inRun> ?run ; <{RS}stepIndex> ?i }}
          GROUP BY ?run""").rows
        rows = [f"{str(run)[:-len('run')]}step/{int(str(m))}" for run, m in found if m is not None]
        store._rsk_last_steps = rows  # type: ignore[attr-defined]
    return rows


def ask(store, text: str) -> Answer:
    """Answer one question over a store that holds steps (see rsk.kb.episodes.episode.with_episodes)."""
    from rsk.kb.graph.timeindex import bind_graphs

    question = compile_question(text)
    sparql = question.sparql
    bound: list[str] = []
    if question.at is not None:
        bound = step_index(store).at(question.at)
        sparql = bind_graphs(sparql, bound, var="step")
    elif question.last_step:
        bound = last_steps(store)
        sparql = bind_graphs(sparql, bound, var="step")
    rows = [[_value(v) for v in row] for row in store.query(sparql).rows]
    if "clips" in question.columns:
        i = question.columns.index("clips")
        for r in rows:
            r[i] = " ".join(sorted((r[i] or "").split(), key=_clip_order))
    answer = Answer(question, question.columns, rows, steps_bound=bound)
    if question.scalar == "count":
        answer.summary = f"{len(rows)} time{'s' if len(rows) != 1 else ''}"
    elif question.scalar == "duration":
        answer.summary = f"{sum(r[2] - r[1] for r in rows):.2f} s in all"
    question.sparql = sparql
    return answer


def _clip_order(iri: str) -> tuple:
    head, _, k = iri.rpartition("/")
    return (head, int(k)) if k.isdigit() else (iri, 0)


def _value(term):
    """A query answer's term (rdflib) as a Python value: numbers as float / int, the rest as text."""
    if term is None:
        return None
    datatype = str(getattr(term, "datatype", None) or "")
    if datatype.endswith(("#double", "#decimal", "#float")):
        return float(str(term))
    if datatype.endswith("#integer"):
        return int(str(term))
    return str(term)
