"""Questions answered from the step table, without a query over the store: the fast path of `ask`.

A day of steps repeats a few dozen sentences, and every step written from one sentence has the same named
graph but for its own IRIs (`<step>`, `<step>/event`). The step table keeps, for each step, what a
question's answer rows take from the default graph (its start and end seconds, caption text and clips),
and groups the steps by the *shape* of their named graph: its triples with the step's own IRIs replaced by
a placeholder, restricted to the predicates a question's GRAPH patterns use (SHAPE_PREDICATES). One step
of each shape stands for all the others (its representative) in a small in-memory store.

A question is answered by running its own compiled SPARQL (the reference, unchanged) over the
representatives only, a few hundred graphs at most, then spreading each representative's answer to the
steps of its shape with their own intervals and clips: the same rows the SPARQL gives over the whole store
(tests/kb/episodes/test_answering.py checks every generated form), at a cost of the shapes plus a few
microseconds per answered step instead of a store query per step.

Why this is exact: the patterns of a question inside `GRAPH ?step { }` name classes and predicates of
the ontology, never a step's IRI, so a renaming of one step's IRIs into another's maps the solutions of one
onto the other's; the names an answer shows are the last segment of an IRI, which the renaming keeps.
A step whose graph names its own IRI anywhere but as the object of rs:inStep is a shape of its own.
Before / after questions follow rs:directlyFollowedBy from step to step: the table keeps those links
and each graph's rs:inStep nodes, and joins them as the SPARQL does, multiplicities included.

`StepTable.build` returns None (the caller keeps the SPARQL path) when the store's steps are not what
rsk writes in a way this relies on: a named graph with rs:inStep to itself that is not a typed rs:Step.
"""
from __future__ import annotations

import re
from bisect import bisect_right
from itertools import product

from rdflib import BNode, Literal, URIRef

from rsk.kb.rdf import RS_NS, nt_term

RS = RS_NS
PROV = "http://www.w3.org/ns/prov#"
RDF_TYPE = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type"
IN_STEP = RS + "inStep"
FOLLOWED = RS + "directlyFollowedBy"
# the predicates of every question's patterns inside GRAPH ?step (rs:directlyFollowedBy is kept apart)
SHAPE_PREDICATES = (RDF_TYPE, IN_STEP, RS + "hasAgent", RS + "hasPatient", RS + "hasSource", RS + "hasDestination",
                    RS + "contains", RS + "pouredInto")
# ... and of their default-graph patterns, which the table holds per step
STEP_PREDICATES = (RS + "startSeconds", RS + "endSeconds", RS + "captionText", PROV + "wasDerivedFrom",
                   RS + "stepIndex", RS + "inRun")
KNOWN = {p.rpartition("#")[2] for p in (*SHAPE_PREDICATES[1:], *STEP_PREDICATES, FOLLOWED)} | {"a"}
SELF = "urn:rsk:shape:self"
PREFIXES = f"PREFIX rs: <{RS}>\nPREFIX prov: <{PROV}>\nPREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n"
VERSION = 1


_nt = nt_term


def value(term):
    """A query answer's term (rdflib) as a Python value: numbers as float / int, the rest as text."""
    if term is None:
        return None
    datatype = str(getattr(term, "datatype", None) or "")
    if datatype.endswith(("#double", "#decimal", "#float")):
        return float(str(term))
    if datatype.endswith("#integer"):
        return int(str(term))
    return str(term)


_py = value


def clip_order(iri: str) -> tuple:
    head, _, k = iri.rpartition("/")
    return (head, int(k)) if k.isdigit() else (iri, 0)


class StepTable:
    """Per step: IRI, caption texts, start and end seconds (each a list: a step may state several), its
    clips (sorted, joined as the answer's clips column) and shape; per shape: its representative's graph;
    the rs:directlyFollowedBy links of each step graph and its rs:inStep nodes."""

    def __init__(self, steps: list[str], texts: list[list], starts: list[list], ends: list[list],
                 clips: list[str], shape_of: list[int], shapes: list[tuple[str, list[str]]],
                 follows: list[tuple[int, str, str]], instep: list[tuple[int, str]]):
        self.steps, self.texts, self.starts, self.ends, self.clips = steps, texts, starts, ends, clips
        self.shape_of, self.shapes, self.follows, self.instep = shape_of, shapes, follows, instep
        self.id_of = {s: i for i, s in enumerate(steps)}
        self.span_list = [list(product(a, b)) for a, b in zip(starts, ends)]  # (start, end) of each step
        self.members: list[list[int]] = [[] for _ in shapes]
        for i, k in enumerate(shape_of):
            self.members[k].append(i)
        self.rep_shape = {rep: k for k, (rep, _) in enumerate(shapes)}
        self.links: dict[tuple[int, str], list[str]] = {}  # (graph, x) -> y: GRAPH g { x directlyFollowedBy y }
        self.linked_in: dict[str, list[tuple[int, str]]] = {}  # y -> (graph, x)
        for g, x, y in follows:
            self.links.setdefault((g, x), []).append(y)
            self.linked_in.setdefault(y, []).append((g, x))
        self.in_step: dict[str, list[int]] = {}  # x -> graphs g with GRAPH g { x rs:inStep g }
        for g, x in instep:
            self.in_step.setdefault(x, []).append(g)
        self._store = None
        self._by_start: dict | None = None
        self.role_rows: tuple | None = None  # (types, roles, classes) when built from a store

    # --- building -------------------------------------------------------------------------------------

    @classmethod
    def build(cls, store) -> "StepTable | None":
        """The table of a store's steps (three queries: the steps' own triples, their graphs' triples of
        SHAPE_PREDICATES and rs:directlyFollowedBy, a check), or None when the store's steps do not fit."""
        orphan = store.query(f"ASK {{ GRAPH ?g {{ ?x <{IN_STEP}> ?g }} FILTER NOT EXISTS {{ ?g a <{RS}Step> }} }}")
        if orphan.boolean:
            return None
        steps: list[str] = []
        id_of: dict[str, int] = {}
        texts: list[list] = []
        starts: list[list] = []
        ends: list[list] = []
        clips: list[list[str]] = []

        def sid(iri: str) -> int:
            i = id_of.get(iri)
            if i is None:
                i = id_of[iri] = len(steps)
                steps.append(iri)
                texts.append([]), starts.append([]), ends.append([]), clips.append([])
            return i

        # FILTER IN, not VALUES: Oxigraph would join VALUES ?p first, reading every quad of those predicates
        # (the clips' too): 2.6 times slower on an hour of steps
        values = ", ".join(f"<{p}>" for p in STEP_PREDICATES[:4])
        where = {RS + "startSeconds": starts, RS + "endSeconds": ends, RS + "captionText": texts}
        for s, p, o in store.query(f"SELECT ?s ?p ?o WHERE {{ ?s a <{RS}Step> OPTIONAL {{ ?s ?p ?o "
                                   f"FILTER(?p IN ({values})) }} }}").rows:
            i = sid(str(s))
            if p is None:
                continue
            p = str(p)
            if p == PROV + "wasDerivedFrom":
                clips[i].append(str(o))
            else:
                v = _py(o)
                if v not in where[p][i]:
                    where[p][i].append(v)
        triples: dict[int, list[tuple]] = {}
        follows: list[tuple[int, str, str]] = []
        instep: list[tuple[int, str]] = []
        values = ", ".join(f"<{p}>" for p in (*SHAPE_PREDICATES, FOLLOWED))
        for g, s, p, o in store.query(f"SELECT ?g ?s ?p ?o WHERE {{ ?g a <{RS}Step> GRAPH ?g {{ ?s ?p ?o }} "
                                      f"FILTER(?p IN ({values})) }}").rows:
            i = id_of[str(g)]
            if str(p) == FOLLOWED:
                follows.append((i, _node(s), _node(o)))
                continue
            if str(p) == IN_STEP and str(o) == str(g):
                instep.append((i, _node(s)))
            triples.setdefault(i, []).append((s, p, o))
        table_roles = _role_rows(steps, triples)
        shape_ids: dict[tuple, int] = {}
        shapes: list[tuple[str, list[str]]] = []
        shape_of = []
        for i, iri in enumerate(steps):
            lines = [f"{_nt(s)} {_nt(p)} {_nt(o)}" for s, p, o in triples.get(i, ())]
            key = tuple(sorted(_normalised(iri, t) for t in triples.get(i, ())))
            k = shape_ids.get(key)
            if k is None:
                k = shape_ids[key] = len(shapes)
                shapes.append((iri, sorted(lines)))
            shape_of.append(k)
        joined = [" ".join(sorted(dict.fromkeys(c), key=clip_order)) for c in clips]
        table = cls(steps, texts, starts, ends, joined, shape_of, shapes, follows, instep)
        table.role_rows = table_roles
        return table

    def role_index(self) -> tuple[list, list, dict]:
        """The step role index's rows (as `build` derives them from every step's triples) from the shapes:
        each representative's, renamed for every step of its shape."""
        if self.role_rows is not None:
            return self.role_rows
        roles_of = {RS + r: r for r in ("hasAgent", "hasPatient", "hasSource", "hasDestination")}
        per_shape = []
        for rep, lines in self.shapes:
            found = [_parse_nt(line) for line in lines]
            events = {s for s, p, o in found if p == IN_STEP and o == rep}
            typed: dict[str, list[str]] = {}
            for s, p, o in found:
                if p == RDF_TYPE:
                    typed.setdefault(s, []).append(o)
            per_shape.append(([o for s, p, o in found if s in events and p == RDF_TYPE],
                              [(roles_of[p], o, typed.get(o, [])) for s, p, o in found if s in events and p in roles_of]))
        types, roles, classes = [], [], {}
        for i, step in enumerate(self.steps):
            rep = self.shapes[self.shape_of[i]][0]
            kinds, fillers = per_shape[self.shape_of[i]]
            types += [(step, c) for c in kinds]
            for role, x, cs in fillers:
                x = _moved(x, rep, step)
                roles.append((step, role, x))
                known = classes.setdefault(x, [])
                known += [c for c in cs if c not in known]
        self.role_rows = (list(dict.fromkeys(types)), list(dict.fromkeys(roles)), classes)
        return self.role_rows

    def to_json(self) -> dict:
        return {"version": VERSION, "steps": self.steps, "texts": self.texts, "starts": self.starts, "ends": self.ends,
                "clips": self.clips, "shape_of": self.shape_of, "shapes": self.shapes, "follows": self.follows,
                "instep": self.instep}

    @classmethod
    def from_json(cls, data: dict) -> "StepTable":
        if data.get("version") != VERSION:
            raise ValueError("another version of the step table")
        return cls(data["steps"], data["texts"], data["starts"], data["ends"], data["clips"], data["shape_of"],
                   [(r, lines) for r, lines in data["shapes"]], [tuple(x) for x in data["follows"]],
                   [tuple(x) for x in data["instep"]])

    # --- answering ------------------------------------------------------------------------------------

    def shape_store(self):
        """The representatives of the shapes in a store in memory (each with a dummy interval: the real
        ones are the table's)."""
        if self._store is None:
            from rsk.kb.graph.store import open_store

            store = open_store(None)
            body = []
            for rep, lines in self.shapes:
                body.append(f"<{rep}> <{RDF_TYPE}> <{RS}Step> .\n<{rep}> <{RS}startSeconds> 0.0 .\n"
                            f"<{rep}> <{RS}endSeconds> 0.0 .\n")
                if lines:
                    body.append(f"GRAPH <{rep}> {{\n" + "".join(line + " .\n" for line in lines) + "}\n")
            store.write("".join(body))
            self._store = store
        return self._store

    def spans(self, i: int) -> list[tuple]:
        return self.span_list[i]

    def answer(self, question, at_steps: list[str] | None = None) -> list[list] | None:
        """The rows of `question` (as `ask` gives them, before sorting), or None for a form the table does
        not answer (what comes next: a few last steps, the SPARQL reads them directly)."""
        body = question.sparql[len(PREFIXES):] if question.sparql.startswith(PREFIXES) else question.sparql
        used = set(re.findall(r"\b(?:rs|prov|rdfs):([a-z]\w*)", body))
        if question.last_step or not used <= KNOWN | {"wasDerivedFrom"}:
            return None
        if question.form in ("before", "after"):
            return self._follow(question)
        if question.latest:
            return self._latest(question)
        return self._select(question, at_steps)

    def _select(self, question, at_steps: list[str] | None) -> list[list]:
        """step_select forms: SELECT ?xName ?start ?end ?step ?clips, one row per name and interval."""
        from rsk.kb.graph.timeindex import bind_graphs

        names: dict[int, list] = {}
        sparql = question.sparql
        if at_steps is not None:  # only the shapes of the steps at T
            ids = [self.id_of[s] for s in at_steps if s in self.id_of]
            sparql = bind_graphs(sparql, sorted({self.shapes[self.shape_of[i]][0] for i in ids}), var="step")
        for row in self.shape_store().query(sparql).rows:
            names.setdefault(self.rep_shape[str(row[3])], []).append(_py(row[0]))
        if at_steps is not None:
            ids = [i for i in ids if self.shape_of[i] in names]
        else:
            ids = [i for k in names for i in self.members[k]]
        steps, clips, shape_of, spans = self.steps, self.clips, self.shape_of, self.span_list
        return [[name, a, b, steps[i], clips[i]] for i in ids for a, b in spans[i] for name in names[shape_of[i]]]

    def _latest(self, question) -> list[list]:
        """contents: the latest step that tells (ORDER BY DESC(?start) DESC(?substance) DESC(?end) DESC(?step))."""
        told: dict[int, list[tuple]] = {}
        sparql = (PREFIXES + "SELECT ?step ?substance (REPLACE(STR(?substance), \"^.*[/#]\", \"\") AS ?name) "
                  f"WHERE {{ ?step a rs:Step GRAPH ?step {{ {question.pattern} }} }}")
        for step, substance, name in self.shape_store().query(sparql).rows:
            told.setdefault(self.rep_shape[str(step)], []).append((substance, _py(name)))
        best, row = None, None
        until = question.until
        for k, sols in told.items():
            rep = self.shapes[k][0]
            for i, a in self._latest_members(k, until):
                iri = self.steps[i]
                for b in self.ends[i]:
                    for substance, name in sols:
                        key = (_order(a), _order(_moved(substance, rep, iri)), _order(b), iri)
                        if best is None or key > best:
                            best, row = key, [name, a, b, iri]
        return [row] if row is not None else []

    def _latest_members(self, k: int, until: float | None) -> list[tuple[int, object]]:
        """The members of shape k with the latest start (by `until`, if given), with that start: the only
        ones the latest answer can come from. A start that is no number (rsk never writes one) is put after
        the numbers here; SPARQL leaves the order of such literals to the engine."""
        if self._by_start is None:
            self._by_start = {}
        found = self._by_start.get(k)
        if found is None:
            numbers = sorted((a, i) for i in self.members[k] for a in self.starts[i]
                             if isinstance(a, (int, float)) and not isinstance(a, bool))
            others = [(a, i) for i in self.members[k] for a in self.starts[i]
                      if not (isinstance(a, (int, float)) and not isinstance(a, bool))]
            found = self._by_start[k] = ([a for a, _ in numbers], numbers, others)
        keys, numbers, others = found
        if until is None and others:  # SPARQL orders literals that are no numbers after numbers
            top = max(_order(a) for a, _ in others)
            return [(i, a) for a, i in others if _order(a) == top]
        end = bisect_right(keys, until) if until is not None else len(keys)
        if end == 0:
            return []
        last = keys[end - 1]
        out = []
        j = end - 1
        while j >= 0 and keys[j] == last:
            out.append((numbers[j][1], numbers[j][0]))
            j -= 1
        return out

    def _follow(self, question) -> list[list]:
        """before / after: SELECT ?text ?ostart ?oend ?ostep, one row per solution (no GROUP BY)."""
        events: dict[int, list] = {}
        sparql = PREFIXES + f"SELECT ?step ?ev WHERE {{ ?step a rs:Step GRAPH ?step {{ {question.pattern} }} }}"
        for step, ev in self.shape_store().query(sparql).rows:
            events.setdefault(self.rep_shape[str(step)], []).append(_node(ev))
        rows = []
        for k, evs in events.items():
            rep = self.shapes[k][0]
            for i in self.members[k]:
                iri = self.steps[i]
                for ev in evs:
                    ev = _moved(ev, rep, iri)
                    if question.form == "after":
                        others = [(y, g) for y in self.links.get((i, ev), ()) for g in self.in_step.get(y, ())]
                    else:
                        others = [(x, g) for g, x in self.linked_in.get(ev, ()) if g in self.in_step.get(x, ())]
                    for _, g in others:
                        for text, a, b in product(self.texts[g], self.starts[g], self.ends[g]):
                            rows.append([text, a, b, self.steps[g]])
        return rows


def _role_rows(steps: list[str], triples: dict[int, list[tuple]]) -> tuple[list, list, dict]:
    """The step role index's rows (rsk.kb.episodes.question.StepRoles) from the step graphs' triples: the
    classes and role fillers of each event `rs:inStep` its step, and each filler's classes in the graph."""
    roles_of = {RS + r: r for r in ("hasAgent", "hasPatient", "hasSource", "hasDestination")}
    types, roles, classes = [], [], {}
    for i, found in triples.items():
        step = steps[i]
        events = {str(s) for s, p, o in found if str(p) == IN_STEP and str(o) == step}
        typed: dict[str, list[str]] = {}
        for s, p, o in found:
            if str(p) == RDF_TYPE:
                typed.setdefault(str(s), []).append(str(o))
        for s, p, o in found:
            if str(s) not in events:
                continue
            if str(p) == RDF_TYPE:
                types.append((step, str(o)))
            elif str(p) in roles_of:
                roles.append((step, roles_of[str(p)], str(o)))
                for c in typed.get(str(o), ()):
                    known = classes.setdefault(str(o), [])
                    if c not in known:
                        known.append(c)
    return list(dict.fromkeys(types)), list(dict.fromkeys(roles)), classes


def _parse_nt(line: str) -> tuple[str, str, str]:
    """(s, p, o) of an N-Triples line as `nt_term` writes it: IRIs without their brackets, blank nodes and
    literals as written."""
    s, p, o = line.split(" ", 2)
    unwrap = lambda t: t[1:-1] if t.startswith("<") and t.endswith(">") else t  # noqa: E731
    return unwrap(s), unwrap(p), unwrap(o)


def _node(term) -> str:
    """An IRI as its string, a blank node as `_:id` (kept apart from IRIs)."""
    return f"_:{term}" if isinstance(term, BNode) else str(term)


def _normalised(step: str, triple: tuple) -> str:
    """A triple of step graph `step` with the step's own IRIs replaced by the placeholder (its own IRI only
    as the object of rs:inStep: anywhere else it stays, which makes the step a shape of its own)."""
    s, p, o = triple
    out = []
    for pos, t in enumerate((s, p, o)):
        if isinstance(t, URIRef):
            v = str(t)
            if v.startswith(step + "/"):
                out.append("<" + SELF + v[len(step):] + ">")
                continue
            if v == step and pos == 2 and str(p) == IN_STEP:
                out.append("<" + SELF + ">")
                continue
        out.append(_nt(t))
    return " ".join(out)


def _moved(term, rep: str, step: str):
    """A term of the representative `rep`'s graph as the same term of `step`'s graph."""
    if term is None:
        return None
    v = term if isinstance(term, str) else _node(term)
    if v.startswith(rep + "/"):
        return step + v[len(rep):]
    return term if not isinstance(term, str) else v


def _order(v) -> tuple:
    """SPARQL's ORDER BY order (unbound, blank nodes, IRIs, literals) as a sortable key."""
    if v is None:
        return (0, "")
    if isinstance(v, BNode):
        return (1, str(v))
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return (3, v)
    if isinstance(v, URIRef) or isinstance(v, str) and not isinstance(v, Literal):
        return (2, str(v))
    return (4, str(v))
