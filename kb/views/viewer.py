"""A self-contained HTML report of a dynamic graph: timeline, graph at each moment, attention, answers.

    html = build_report("examples/demo_graph.trig")     # one file: no CDN, works offline

Above the clips' confidence strip, the run's steps and tasks as bars over the clips they were derived
from (read from the source, or smoothed from its clips in memory when it has none, as `rsk ask` does).
The page holds one Graphviz layout of everything the run asserts (entities are stable across clips,
so one layout serves every moment and the picture does not jump); choosing a clip only switches CSS
classes: what the clip asserts is lit, what came before is faded, what comes later is hidden. So a
run of 1,000 clips costs one Graphviz call at build time and opens at once. The data (clips, which
nodes and edges each one lights, the answers to a few standard SPARQL questions computed at build
time, attention maps as data URIs) sits in the page as JSON.
"""
from __future__ import annotations

import base64
import html
import json
import re
from importlib.resources import files
from pathlib import Path

from rdflib import Dataset, Graph, Literal, URIRef

from rsk.errors import QueryError
from rsk.kb.rdf import RS_NS
from rsk.kb.views.draw import (
    ClipFacts,
    ClipInfo,
    Quads,
    EDGE_LEGEND,
    EDGE_STYLE,
    NODE_STYLE,
    Scene,
    build_scene,
    clip_facts,
    edge_ids,
    entity_types,
    read_quads,
    read_clips,
    render_dot,
    scene_dot,
    select_clips,
)

PREFIXES = f"PREFIX rs: <{RS_NS}>\n"

# (question, SPARQL over the contract's model: facts in clip graphs ?g, clip times in the default
# graph); a window binds ?g to its clips, as `rsk sparql --between` does.
QUESTIONS = (
    ("What is held, by whom, and when?", """SELECT ?agent ?object (COUNT(DISTINCT ?g) AS ?clips) (MIN(?start) AS ?from) (MAX(?end) AS ?to)
WHERE {
  GRAPH ?g { ?agent rs:holds ?object }
  ?g a rs:Clip ; rs:startSeconds ?start ; rs:endSeconds ?end .
}
GROUP BY ?agent ?object ORDER BY ?from"""),
    ("What was poured where?", """SELECT ?substance ?source ?destination (COUNT(DISTINCT ?g) AS ?clips) (MIN(?start) AS ?from) (MAX(?end) AS ?to)
WHERE {
  GRAPH ?g { ?substance rs:pouredInto ?destination . OPTIONAL { ?substance rs:pouredFrom ?source } }
  ?g a rs:Clip ; rs:startSeconds ?start ; rs:endSeconds ?end .
}
GROUP BY ?substance ?source ?destination ORDER BY ?from"""),
    ("What did each manipulator grasp?", """SELECT ?agent ?object (COUNT(DISTINCT ?g) AS ?clips) (MIN(?start) AS ?from) (MAX(?end) AS ?to)
WHERE {
  GRAPH ?g { ?agent rs:grasps ?object }
  ?g a rs:Clip ; rs:startSeconds ?start ; rs:endSeconds ?end .
}
GROUP BY ?agent ?object ORDER BY ?from"""),
    ("Which captions is the model least sure of?", """SELECT ?index ?caption ?confidence ?from
WHERE {
  ?g a rs:Clip ; rs:clipIndex ?index ; rs:captionText ?caption ; rs:confidence ?confidence ;
        rs:startSeconds ?from .
}
ORDER BY ?confidence LIMIT 5"""),
)


def _asset(name: str) -> str:
    return (files("rsk.kb.views") / "viewer" / name).read_text(encoding="utf-8")


def build_report(source: "str | Path | Dataset | Graph | Quads", title: str | None = None,
                 between: tuple[float, float] | None = None, assets: "list[Path] | None" = None) -> str:
    """The HTML page for a saved graph, store or endpoint (optionally only a window of it).

    Attention images a clip names are embedded only when they lie under the graph's own folder or
    one of `assets` (a graph from elsewhere must not put any local image into the page)."""
    data = read_quads(source)
    clips, when = select_clips(read_clips(data), between=between)
    facts = clip_facts(data, clips)
    name = title or (Path(str(source)).name if isinstance(source, (str, Path)) else "dynamic graph")
    scene = build_scene(data, clips, "", ontology=True, facts=facts)
    svg = _layout_svg(scene)
    base_dir = Path(str(source)).parent if isinstance(source, (str, Path)) and Path(str(source)).exists() else None
    roots = [Path(a).resolve() for a in (assets or [])] + ([base_dir.resolve()] if base_dir is not None else [])
    payload = _payload(data, scene, clips, facts, base_dir,
                       window=[c.iri for c in clips] if between is not None else None, roots=roots)
    payload.update(_episodes(data, clips))
    payload["title"] = f"{name} · {len(clips)} clips · {when}"
    return _page(payload, svg)


def _episode_store(data: Quads):
    """A store holding the source (rdflib input is copied into memory)."""
    if data.store is not None:
        return data.store
    from rsk.kb.graph.store import open_store

    mem = open_store(None)
    if data.dataset is not None:
        mem.load(data.dataset.serialize(format="nquads"), "nquads")
    return mem


def _episodes(data: Quads, clips: list[ClipInfo]) -> dict:
    """Steps and tasks over the shown clips: for each, the positions of its first and last clip."""
    from rsk.kb.episodes.episode import steps_of

    steps, tasks, derived = steps_of(_episode_store(data))
    _, labels = entity_types(data)
    position = {c.iri: k for k, c in enumerate(clips)}
    out_steps, step_at = [], {}
    clip_step = [-1] * len(clips)
    for rec in steps:
        ks = [position[c] for c in rec.clips if c in position]
        if not ks:
            continue
        step_at[rec.iri] = len(out_steps)
        for k in ks:
            clip_step[k] = len(out_steps)
        out_steps.append({"i": rec.index, "s": round(rec.start, 3), "e": round(rec.end, 3), "text": rec.sentence,
                          "act": (rec.action or "").rsplit("#", 1)[-1], "conf": None if rec.confidence is None
                          else round(rec.confidence, 3), "a": min(ks), "b": max(ks), "n": len(rec.clips), "task": None})
    out_tasks = []
    for rec in tasks:
        members = [step_at[s] for s in rec.steps if s in step_at]
        if not members:
            continue
        for m in members:
            out_steps[m]["task"] = len(out_tasks)
        roles = {role: labels.get(x, x.rsplit("/", 1)[-1]) for role, x in rec.roles.items()}
        out_tasks.append({"s": round(rec.start, 3), "e": round(rec.end, 3), "label": rec.label,
                          "type": rec.klass.rsplit("#", 1)[-1], "roles": roles, "steps": members,
                          "a": min(out_steps[m]["a"] for m in members), "b": max(out_steps[m]["b"] for m in members)})
    return {"steps": out_steps, "tasks": out_tasks, "clipStep": clip_step, "derived": derived}


def _layout_svg(scene: Scene) -> str:
    svg = render_dot(scene_dot(scene, legend=False, counts=False), fmt="svg").decode()
    svg = svg[svg.index("<svg"):]
    # Scale with its box: keep the viewBox, drop the fixed size in points.
    svg = re.sub(r'<svg width="[^"]*" height="[^"]*"', '<svg id="graph-svg" preserveAspectRatio="xMidYMid meet"', svg, count=1)
    return re.sub(r"<!--.*?-->\n?", "", svg, flags=re.S)


def _payload(data, scene: Scene, clips: list[ClipInfo], facts: dict[str, ClipFacts],
             base_dir: Path | None, window: list[str] | None = None, roots: list[Path] | None = None) -> dict:
    ids = edge_ids(scene)
    _, labels = entity_types(data)
    images: list[str] = []
    image_index: dict[str, int] = {}
    missing = 0
    rows = []
    first: dict[str, int] = {}
    for pos, clip in enumerate(clips):
        f = facts.get(clip.iri, ClipFacts([], []))
        nodes, edges, said = set(), set(), []
        for action, roles in f.events:
            aid = scene.id_for("a_", action)
            nodes.add(aid)
            for role, filler in roles.items():
                fid = scene.id_for("e_", filler)
                nodes.add(fid)
                edges.add(ids.get((aid, role, fid), ""))
        for s, p, o in f.triples:
            sid, oid = scene.id_for("e_", s), scene.id_for("e_", o)
            nodes.update((sid, oid))
            edges.add(ids.get((sid, p, oid), ""))
            said.append([labels.get(s, sid[2:]), p, labels.get(o, oid[2:])])
        edges.discard("")
        for i in sorted(nodes | edges):  # in order: the page is the same bytes for the same graph in every run
            first.setdefault(i, pos)
        att = None
        if clip.attention:
            att, found = _image(clip.attention, base_dir, images, image_index, roots or [])
            missing += not found
        rows.append({"i": clip.index, "s": round(clip.start, 3), "e": round(clip.end, 3), "cap": clip.caption,
                     "conf": None if clip.confidence is None else round(clip.confidence, 4), "att": att,
                     "n": sorted(nodes), "d": sorted(edges), "facts": said})
    _propagate_ontology(scene, ids, first)
    return {
        "clips": rows,
        "first": first,
        "classes": _class_closure(scene, ids),
        "images": images,
        "missingImages": missing,
        "answers": answers(data, labels, window),
        "legend": {"nodes": {k: {"fill": v["fillcolor"], "stroke": v["color"], "shape": v["shape"]}
                             for k, v in NODE_STYLE.items()},
                   "edges": [[g, text, EDGE_STYLE[g]["color"], EDGE_STYLE[g]["style"]] for g, text in EDGE_LEGEND]},
    }


def _propagate_ontology(scene: Scene, ids: dict, first: dict[str, int]) -> None:
    """A class shows from the first clip that mentions one of its instances (or subclasses)."""
    changed = True
    while changed:
        changed = False
        for key, eid in ids.items():
            e = scene.edges[key]
            if e.group not in ("type", "subclass", "restriction") or e.source not in first:
                continue
            at = first[e.source]
            for i in (eid, e.target):
                if first.get(i, 1 << 30) > at:
                    first[i] = at
                    changed = True


def _class_closure(scene: Scene, ids: dict) -> dict[str, list[str]]:
    """Per entity, the ids of its classes and their axioms (its G_e), lit with the entity."""
    out_edges: dict[str, list[tuple[str, str, str]]] = {}
    for key, eid in ids.items():
        e = scene.edges[key]
        if e.group in ("type", "subclass", "restriction"):
            out_edges.setdefault(e.source, []).append((eid, e.target, e.group))
    closure = {}
    for node in scene.nodes.values():
        if node.kind in ("class", "action") or node.id not in out_edges:
            continue
        seen: list[str] = []
        todo = [node.id]
        visited = {node.id}
        while todo:
            for eid, target, group in out_edges.get(todo.pop(), ()):
                seen.append(eid)
                if target not in visited:
                    visited.add(target)
                    seen.append(target)
                    # Restriction fillers are shown but not expanded: their own axioms are another G_e.
                    if group != "restriction":
                        todo.append(target)
        closure[node.id] = seen
    return closure


MAX_IMAGE_BYTES = 32 << 20


def _image(path: str, base_dir: Path | None, images: list[str], index: dict[str, int],
           roots: list[Path]) -> tuple[int | None, bool]:
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    key = str(p)
    if key in index:
        return index[key], True
    try:
        real = p.resolve()
        if not any(real.is_relative_to(root) for root in roots) or not real.is_file():
            return None, False  # outside the graph's folder and --assets: never read
        if real.stat().st_size > MAX_IMAGE_BYTES:
            return None, False
        raw = real.read_bytes()
    except OSError:
        return None, False
    mime = "image/png" if raw[:8] == b"\x89PNG\r\n\x1a\n" else "image/jpeg" if raw[:2] == b"\xff\xd8" else None
    if mime is None:
        return None, False
    index[key] = len(images)
    images.append(f"data:{mime};base64,{base64.b64encode(raw).decode()}")
    return index[key], True


def answers(data: Quads, labels: dict | None = None, window: list[str] | None = None) -> list[dict]:
    """The standard questions answered with SPARQL over the graph (or the clip graphs of a window):
    question, query, columns, rows."""
    from rsk.kb.graph.timeindex import bind_graphs

    labels = labels if labels is not None else entity_types(data)[1]
    out = []
    for question, text in QUESTIONS:
        query = PREFIXES + text
        if window is not None:
            query = bind_graphs(query, window)
        columns, rows = _select(data, query)
        cells = [[_cell(v, labels) for v in row] for row in rows]
        out.append({"question": question, "sparql": text, "columns": columns, "rows": cells})
    return out


def _select(data: Quads, query: str) -> tuple[list[str], list[tuple]]:
    """Run a SELECT on the source's own engine (Oxigraph, an endpoint) or on rdflib data."""
    if data.store is not None:
        from rsk.kb.graph.sources import sparql

        result = sparql(data.store, query)
        return list(result.variables), [tuple(row) for row in result.rows]
    source = data.dataset if data.dataset is not None else Dataset()
    try:
        result = source.query(query)
    except Exception as exc:  # rdflib raises its own parser and evaluation errors
        raise QueryError(f"standard question failed on this graph: {str(exc).splitlines()[0]}") from None
    return [str(v) for v in result.vars], [tuple(row) for row in result]


def _cell(value, labels: dict):
    if value is None:
        return ""
    if isinstance(value, URIRef):
        return labels.get(str(value), str(value).rsplit("/", 1)[-1])
    py = value.toPython()
    if isinstance(py, float):
        return round(py, 3)
    return py if isinstance(py, int) else str(py)


def _page(payload: dict, svg: str) -> str:
    # No "<" at all inside the data's <script>: neither "</script" nor "<!--" can end or hide it.
    blob = json.dumps(payload, ensure_ascii=False, separators=(",", ":")).replace("<", "\\u003c")
    values = {"/*RSK_CSS*/": _asset("viewer.css"), "/*RSK_JS*/": _asset("viewer.js"),
              "<!--RSK_SVG-->": svg, "RSK_TITLE": html.escape(payload["title"]), "RSK_DATA": blob}
    # One pass, so a marker-like string inside the data is never substituted again.
    pattern = re.compile("|".join(re.escape(m) for m in values))
    return pattern.sub(lambda m: values[m.group(0)], _asset("viewer.html"))
