"""The import layering of rsk, read from the source (every import, the lazy ones inside functions too).

- no import cycles between rsk's modules;
- the store protocol at the bottom of kb: it needs only the errors, the RDF plumbing and the time index;
- the backends need only the protocol and what sits below it;
- captioner never imports kb, kb never imports torch, the captioner or the CLI, the shared clip
  record needs nothing of rsk, and no library module imports typer;
- nothing outside the backends reaches into a store's pyoxigraph object;
- the rs: namespace is spelled only in kb/ontology/terms.py.
"""
from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

import pytest

from .conftest import ROOT

PACKAGES = {"rsk": ROOT / "rsk", "rsk.kb": ROOT / "kb", "rsk.captioner": ROOT / "captioner", "rsk.cli": ROOT / "cli"}

KNOWN_CYCLES: list[set[str]] = []  # the knowledge <-> linking cycle went with the one Ontology index
NAMESPACE_ALLOWED = {"kb/ontology/terms.py"}
# What everything may stand on: the errors, the RDF plumbing, the names of terms (standard library
# only, so the cached `rsk reason` reads them without rdflib), the term list, the time index and the
# reading back of cache files as untrusted input (standard library only).
BOTTOM = {"rsk.errors", "rsk.kb.rdf", "rsk.kb.ontology.names", "rsk.kb.graph.timeindex", "rsk.kb.ontology.terms",
          "rsk.kb.cachefile"}


@lru_cache(maxsize=1)
def modules() -> dict[str, Path]:
    out = {}
    for prefix, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([prefix, *parts])] = path
    return out


def imported(path: Path) -> set[str]:
    """Every module name an import statement in the file names (top level or inside a function)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


@lru_cache(maxsize=1)
def graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: {m for m in imported(path) if m in mods and m != name} for name, path in mods.items()}


def reachable(start: str) -> set[str]:
    g, seen, todo = graph(), set(), [start]
    while todo:
        for nxt in g[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def cycles() -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    g = graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(component)

    for v in sorted(g):
        if v not in index:
            visit(v)
    return found


def test_the_scan_sees_the_modules_and_their_lazy_imports():
    assert {"rsk.kb.graph.store", "rsk.kb.graph.backends.embedded", "rsk.captioner.pipeline", "rsk.clip"} <= set(modules())
    assert "rsk.kb.ontology.command" in graph()["rsk.kb.graph.dynamic_graph"]  # imported inside a method


def test_no_import_cycles():
    assert [c for c in cycles() if c not in KNOWN_CYCLES] == []


def test_the_store_protocol_is_at_the_bottom_of_kb():
    below = reachable("rsk.kb.graph.store")
    assert below <= BOTTOM, below
    for name in below:  # and nothing it stands on reaches back up
        assert "rsk.kb.graph.store" not in reachable(name)


@pytest.mark.parametrize("backend", ["memory", "embedded", "remote"])
def test_a_backend_needs_only_the_protocol_and_what_is_below_it(backend):
    allowed = BOTTOM | {"rsk.kb.graph.store", "rsk.kb.graph.cliplog", "rsk.kb.safe_parse"} | {
        f"rsk.kb.graph.backends.{b}" for b in ("memory", "embedded", "remote")}
    assert reachable(f"rsk.kb.graph.backends.{backend}") <= allowed


def inside(name: str, *packages: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def test_the_halves_of_rsk_stay_apart():
    for name, path in modules().items():
        names = imported(path)
        if inside(name, "rsk.captioner"):
            assert not {n for n in names if inside(n, "rsk.kb", "rsk.cli")}, name
        if inside(name, "rsk.kb"):
            assert not {n for n in names if inside(n, "torch", "rsk.captioner", "rsk.cli")}, name
        if not inside(name, "rsk.cli"):
            assert "typer" not in names, f"{name}: library code never imports typer"
    assert not {n for n in imported(modules()["rsk.clip"]) if n.startswith("rsk")}


def test_nothing_reaches_into_a_stores_pyoxigraph_object():
    backends = ROOT / "kb" / "graph" / "backends"
    for name, path in modules().items():
        if path.parent == backends:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("ox", "_ox"):
                raise AssertionError(f"{path.relative_to(ROOT)}:{node.lineno}: .{node.attr} reaches into a store")


def test_only_the_registry_and_the_endpoint_know_a_backend():
    """Everything else opens stores through open_store and speaks the protocol, so a new backend is one
    file; the registry names backends by strings, and `rsk serve` serves a store directory."""
    knows = {name for name, path in modules().items()
             if any(inside(m, "rsk.kb.graph.backends") for m in imported(path))
             and not inside(name, "rsk.kb.graph.backends")}
    assert knows <= {"rsk.kb.graph.serve"}, knows


def test_stores_are_used_through_the_protocol_only():
    """Outside the backends (and the protocol), nothing hangs attributes on a store object or asks it
    for one the protocol lacks by getattr: a cache or a backend's own field belongs beside it."""
    found = []
    for name, path in modules().items():
        if inside(name, "rsk.kb.graph.backends") or name == "rsk.kb.graph.store":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AugAssign) else []
            for t in targets:
                if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "store":
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(t)} =")
            if (isinstance(node, ast.Call) and ast.unparse(node.func) in ("getattr", "setattr", "hasattr")
                    and node.args and ast.unparse(node.args[0]) == "store"):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert found == []


def test_the_rs_namespace_is_spelled_only_in_terms():
    spelled = {str(p.relative_to(ROOT)) for p in modules().values() if "w3id.org/rsk/onto#" in p.read_text()}
    assert spelled <= NAMESPACE_ALLOWED and "kb/ontology/terms.py" in spelled


def test_one_open_store_and_a_thin_caption_command():
    defined = {}
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name in ("open_store", "load_source", "load_file"):
                defined.setdefault(node.name, []).append(name)
    assert defined["open_store"] == ["rsk.kb.graph.store"]
    # shacl.load_source hands the engines a pyoxigraph copy of what open_store opened
    assert defined.get("load_source", []) == ["rsk.kb.rules.shacl"] and "load_file" not in defined
    assert "open_store(" in modules()["rsk.kb.rules.shacl"].read_text()
    # issue 17's budget: argument parsing (one declared option a line) and the two library calls
    caption = (ROOT / "cli" / "caption.py").read_text()
    assert len(caption.splitlines()) <= 40
    # the growth is declarations only: every parameter a typer option, the body one library call
    (fn,) = [n for n in ast.parse(caption).body if isinstance(n, ast.FunctionDef)]
    assert all(isinstance(d, ast.Call) and ast.unparse(d.func).startswith("typer.") for d in fn.args.defaults)
    body = fn.body[1:]  # after the docstring
    calls = [ast.unparse(n) for n in ast.walk(ast.Module(body=body, type_ignores=[]))
             if isinstance(n, ast.Call) and ast.unparse(n.func) in ("record_run", "caption_clips")]
    assert len(body) <= 6 and len(calls) == 2, [ast.unparse(n)[:60] for n in body]


def test_the_architecture_table_names_every_module_of_kb():
    """docs/architecture.md says where to change what; a module it does not name is one a newcomer
    cannot find from the docs (named by its path, its file name, or its folder as a whole)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    missing = []
    for path in sorted((ROOT / "kb").rglob("*.py")):
        rel = path.relative_to(ROOT)
        if path.name == "__init__.py":
            continue
        if str(rel) not in text and f"`{path.name}`" not in text and f"`{rel.parent}/`" not in text:
            missing.append(str(rel))
    assert missing == []
