"""The one way in for every RDF file rsk reads: bounded in size, entities and nesting; nothing fetched.

    load_oxigraph(store, path, fmt)   # saved graphs (sparql, info, validate, merge, draw, view)
    parse_rdflib(graph, path, fmt)    # ontologies and shapes (stats, report, query, parse, validate)
    check_file(path)                  # the checks alone (the reasoner, before owlready2 reads a file)

A file is refused with one line (GraphLoadError by default, exit 3), before any parser expands or
fetches anything, when
- it is bigger than the byte budget, `RSK_MAX_INPUT_BYTES` (default 2 GiB), or holds more triples
  than the triple budget, `RSK_MAX_TRIPLES` (default 20 million; counted while Oxigraph loads);
- it is RDF/XML that declares a parameter or an external entity (XXE), whose internal entities would
  add more than `MAX_ENTITY_EXPANSION` (16 MiB) to the document (a 1.2 KB "billion laughs" file
  would otherwise hang an rdflib load for hours, and a 300 KB one grew Oxigraph to 10 GB), or whose
  elements nest deeper than `MAX_XML_DEPTH` (Oxigraph's RDF/XML parser takes time quadratic in the
  depth: 9 s at 20,000 levels). Internal entities themselves are fine: Protégé writes `&owl;`;
- it is JSON-LD whose `@context` (or `@import`) names a document: an http(s) context is never
  fetched, a local one (`file:` or relative) is read only when it lies under a folder given with
  `rsk --allow-imports DIR`, and is then inlined so no parser loads anything itself.

The same folders allow `owl:imports` of local files in `rsk reason` (kb.ontology.reasoner).
"""
from __future__ import annotations

import contextlib
import contextvars
import itertools
import json
import os
import re
from pathlib import Path
from typing import Iterator, Sequence

from rsk.errors import GraphLoadError, RskError

DEFAULT_MAX_BYTES = 2 << 30
DEFAULT_MAX_TRIPLES = 20_000_000
MAX_ENTITY_EXPANSION = 16 << 20
MAX_XML_DEPTH = 512
MAX_ENTITIES = 10_000
_PREDEFINED = {"amp", "lt", "gt", "quot", "apos"}

_ALLOWED: contextvars.ContextVar[tuple[Path, ...]] = contextvars.ContextVar("rsk_allow_imports", default=())


class _Refused(Exception):
    """Raised inside expat's callbacks to stop the scan; turned into the caller's error class."""


def max_bytes() -> int:
    return _env_int("RSK_MAX_INPUT_BYTES", DEFAULT_MAX_BYTES)


def max_triples() -> int:
    return _env_int("RSK_MAX_TRIPLES", DEFAULT_MAX_TRIPLES)


def _env_int(name: str, default: int) -> int:
    text = os.environ.get(name, "").strip().replace("_", "")
    if not text:
        return default
    try:
        value = int(float(text))
    except ValueError:
        value = 0
    if value <= 0:
        from rsk.errors import UsageError

        raise UsageError(f"{name}={os.environ[name]!r}: must be a positive whole number")
    return value


# --- where local documents may be read from -------------------------------------------------------

@contextlib.contextmanager
def allow_imports(folders: Sequence[str | Path]) -> Iterator[tuple[Path, ...]]:
    """Within the block, local JSON-LD contexts and owl:imports under these folders may be read."""
    resolved = tuple(Path(f).resolve() for f in folders)
    for folder in resolved:
        if not folder.is_dir():
            from rsk.errors import UsageError

            raise UsageError(f"--allow-imports {folder}: not a folder")
    token = _ALLOWED.set(_ALLOWED.get() + resolved)
    try:
        yield resolved
    finally:
        _ALLOWED.reset(token)


def allowed_folders() -> tuple[Path, ...]:
    return _ALLOWED.get()


def allowed_local(path: Path) -> bool:
    """Whether a local document may be read: a regular file under an --allow-imports folder."""
    try:
        real = path.resolve()
    except OSError:
        return False
    return real.is_file() and any(real.is_relative_to(folder) for folder in _ALLOWED.get())


# --- the checks -----------------------------------------------------------------------------------

def kind_of(path: Path, fmt: str | None = None) -> str:
    """'xml', 'jsonld' or 'text' (Turtle, TriG, N-Triples, N-Quads: no entities, no contexts)."""
    name = (fmt or "").lower().replace("_", "-")
    if name in ("xml", "rdf-xml", "rdf/xml", "application/rdf+xml", "pretty-xml"):
        return "xml"
    if name in ("json-ld", "jsonld", "application/ld+json"):
        return "jsonld"
    if name:
        return "text"
    suffix = path.suffix.lower()
    if suffix in (".rdf", ".owl", ".xml", ".owx"):
        return "xml"
    if suffix in (".jsonld", ".json"):
        return "jsonld"
    return "text"


def check_file(path: str | Path, fmt: str | None = None, *, error: type[RskError] = GraphLoadError) -> bytes | None:
    """Refuse an unsafe file (see the module docstring); returns JSON-LD with its contexts inlined,
    else None (the file can be parsed as it is)."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None
    if not path.is_file():
        raise error(f"{path}: not a regular file")
    limit = max_bytes()
    if size > limit:
        raise error(f"{path}: {_size(size)} is over the input limit of {_size(limit)}; raise "
                    "RSK_MAX_INPUT_BYTES if you trust the file, or load it into a store (rsk merge)")
    kind = kind_of(path, fmt)
    try:
        if kind == "xml":
            _scan_xml(path, limit)
        elif kind == "jsonld":
            return _inline_contexts(path)
    except _Refused as exc:
        raise error(f"{path}: {exc}") from None
    return None


def _size(n: int) -> str:
    for unit, step in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= step:
            return f"{n / step:.1f} {unit}"
    return f"{n} bytes"


def _scan_xml(path: Path, limit: int) -> None:
    """Refuse parameter and external entities, internal ones that would add too much, and deep
    nesting. Three linear passes, none of which expands an entity in text: expat reads the DTD
    (up to the first element), a count of the entity references in the rest bounds what they add
    (attributes included), and expat, expanding only attribute values, measures the nesting."""
    from xml.parsers import expat

    values: dict[str, str] = {}
    lengths: dict[str, int] = {}

    def entity_decl(name, is_parameter, value, base, system_id, public_id, notation):
        if is_parameter:
            raise _Refused(f"declares the parameter entity %{name}; rsk does not read DTD parameter "
                           "entities (remove the declaration)")
        if value is None:
            raise _Refused(f"declares the external entity &{name}; ({system_id or public_id}); rsk never "
                           "reads external entities (inline the text, or remove the declaration)")
        if len(values) >= MAX_ENTITIES:
            raise _Refused(f"declares over {MAX_ENTITIES:,} entities; remove them")
        values[name] = value

    def external_ref(context, base, system_id, public_id):
        raise _Refused(f"refers to the external entity {system_id or public_id}; rsk never reads "
                       "external entities")

    def expanded(name: str, seen: tuple[str, ...] = ()) -> int:
        if name in lengths:
            return lengths[name]
        if name in seen:
            raise _Refused(f"the entity &{name}; refers to itself")
        total = len(values[name])
        for ref in _references(values[name]):
            if ref in values:
                total += expanded(ref, seen + (name,)) - (len(ref) + 2)
                if total > MAX_ENTITY_EXPANSION:
                    raise _Refused(f"the entity &{name}; expands past {_size(MAX_ENTITY_EXPANSION)} "
                                   "(an entity expansion attack?); rsk refuses it")
        lengths[name] = total
        return total

    def new_parser(stop_at_first_element: bool):
        parser = expat.ParserCreate()
        parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
        parser.EntityDeclHandler = entity_decl
        parser.ExternalEntityRefHandler = external_ref
        parser.DefaultHandler = lambda data: None  # set, it keeps expat from expanding entities in text
        if stop_at_first_element:
            def start(name, attributes):
                raise _BodyStarts(parser.CurrentByteIndex)
            parser.StartElementHandler = start
        return parser

    body = 0
    try:  # 1. the DTD
        _feed(new_parser(True), path)
        return  # no element at all: the real parser says what is wrong
    except _BodyStarts as where:
        body = where.args[0]
    except expat.ExpatError:
        return  # not well-formed: the real parser says where, in its own words
    if values:  # 2. what the entities add, counted on the raw text
        try:
            for name in values:
                expanded(name)
        except RecursionError:
            raise _Refused("entities refer to each other too deeply; rsk refuses it") from None
        added = 0
        pattern = re.compile(rb"&([^\s&;<>\"']{1,200});")
        with path.open("rb") as f:
            f.seek(body)
            tail = b""
            while chunk := f.read(1 << 20):
                text = tail + chunk
                cut = max(0, len(text) - 202)
                cut = text.rfind(b"&", cut) if text.rfind(b"&", cut) >= 0 else len(text)
                for m in pattern.finditer(text, 0, cut):
                    name = m.group(1).decode("utf-8", "replace")
                    if name in lengths:
                        added += lengths[name] - len(m.group(0))
                if added > MAX_ENTITY_EXPANSION:
                    raise _Refused(f"its entities would add over {_size(MAX_ENTITY_EXPANSION)} to the "
                                   "document (an entity expansion attack?); rsk refuses it")
                tail = text[cut:]
            for m in pattern.finditer(tail):
                name = m.group(1).decode("utf-8", "replace")
                added += lengths.get(name, len(m.group(0))) - len(m.group(0))
        if added > MAX_ENTITY_EXPANSION:
            raise _Refused(f"its entities would add over {_size(MAX_ENTITY_EXPANSION)} to the document "
                           "(an entity expansion attack?); rsk refuses it")
    depth = 0  # 3. the nesting

    def start(name, attributes):
        nonlocal depth
        depth += 1
        if depth > MAX_XML_DEPTH:
            raise _Refused(f"elements nest over {MAX_XML_DEPTH} deep; rsk refuses deeper RDF/XML "
                           "(flatten it, or convert it to Turtle)")

    def end(name):
        nonlocal depth
        depth -= 1

    parser = new_parser(False)
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        _feed(parser, path)
    except expat.ExpatError:
        return


class _BodyStarts(Exception):
    """The DTD is read: the first element starts at this byte."""


def _feed(parser, path: Path) -> None:
    with path.open("rb") as f:
        while chunk := f.read(1 << 20):
            parser.Parse(chunk, False)
        parser.Parse(b"", True)


def _references(text: str) -> list[str]:
    out, i = [], text.find("&")
    while i >= 0:
        j = text.find(";", i + 1)
        if j < 0:
            break
        out.append(text[i + 1:j])
        i = text.find("&", j + 1)
    return out


def _inline_contexts(path: Path) -> bytes | None:
    """The JSON-LD document with every context it names replaced by the context itself, read from
    an allowed local file; None when it names none (parse the file as it is)."""
    try:
        doc = json.loads(path.read_bytes())
    except RecursionError:
        raise _Refused("JSON nests too deeply to be read; rsk refuses it") from None
    except ValueError:
        return None  # the parser reports the syntax error with its position
    changed = False

    def resolve(ref: str, where: Path, depth: int):
        nonlocal changed
        if ref.startswith(("http://", "https://")):
            raise _Refused(f"its JSON-LD @context <{ref}> is on the network, and rsk never fetches "
                           "one; save it beside the file, point @context at it and pass --allow-imports DIR")
        local = Path(ref[len("file://"):] if ref.startswith("file://") else ref[5:] if ref.startswith("file:") else ref)
        if not local.is_absolute():
            local = where.parent / local
        if not allowed_local(local):
            raise _Refused(f"its JSON-LD @context {ref!r} is a local file; rsk reads one only under a "
                           "folder given with `rsk --allow-imports DIR`")
        if depth > 8:
            raise _Refused("JSON-LD contexts import each other more than 8 deep")
        try:
            loaded = json.loads(local.read_bytes())
        except (OSError, ValueError) as exc:
            raise _Refused(f"its JSON-LD @context {ref!r} cannot be read ({exc})") from None
        changed = True
        inner = loaded.get("@context", {}) if isinstance(loaded, dict) else {}
        return walk_context(inner, local, depth + 1)

    def walk_context(ctx, where: Path, depth: int):
        if isinstance(ctx, str):
            return resolve(ctx, where, depth)
        if isinstance(ctx, list):
            return [walk_context(c, where, depth) for c in ctx]
        if isinstance(ctx, dict):
            out = {}
            for key, value in ctx.items():
                if key == "@import" and isinstance(value, str):
                    imported = resolve(value, where, depth)
                    for k, v in (imported.items() if isinstance(imported, dict) else ()):
                        out.setdefault(k, v)
                    continue
                out[key] = walk(value, where, depth) if key != "@context" else walk_context(value, where, depth)
            return out
        return ctx

    def walk(node, where: Path, depth: int):
        if isinstance(node, list):
            return [walk(n, where, depth) for n in node]
        if isinstance(node, dict):
            return {k: walk_context(v, where, depth) if k == "@context" else walk(v, where, depth)
                    for k, v in node.items()}
        return node

    try:
        inlined = walk(doc, path, 0)
    except RecursionError:
        raise _Refused("JSON nests too deeply to be read; rsk refuses it") from None
    return json.dumps(inlined).encode() if changed else None


# --- loading --------------------------------------------------------------------------------------

def load_oxigraph(store, path: str | Path, fmt, *, error: type[RskError] = GraphLoadError) -> None:
    """Check `path`, then parse it into the pyoxigraph `store` within the triple budget.

    Oxigraph parses in one call when the file is too small to reach the budget (a triple takes at
    least two bytes of text), else quad by quad in batches, stopping at the budget."""
    import pyoxigraph as ox

    path = Path(path)
    data = check_file(path, "json-ld" if fmt == ox.RdfFormat.JSON_LD else
                      "xml" if fmt == ox.RdfFormat.RDF_XML else "text", error=error)
    budget = max_triples()
    source = {"input": data} if data is not None else {"path": str(path)}
    if (len(data) if data is not None else path.stat().st_size) // 2 < budget:
        store.load(format=fmt, **source)
        return
    quads = ox.parse(format=fmt, **source)
    loaded = 0
    while batch := list(itertools.islice(quads, 100_000)):
        loaded += len(batch)
        if loaded > budget:
            raise error(f"{path}: holds over {budget:,} triples, the triple budget; raise "
                        "RSK_MAX_TRIPLES if you trust the file, or load it into a store (rsk merge)")
        store.extend(batch)


def read_graph_file(store, path: Path, fmt) -> None:
    """Parse one saved graph file into the pyoxigraph `store` (bounded as load_oxigraph), with the
    error a user reads: GraphLoadError `file:line:column: not valid FORMAT: why (fix the file)`."""
    if not path.exists():
        raise GraphLoadError(f"{path}: no such file")
    try:
        load_oxigraph(store, path, fmt)  # bounded: entities, nesting, bytes, triples; nothing fetched
    except SyntaxError as exc:
        where = ""
        if exc.lineno:
            where = f":{exc.lineno}" + (f":{exc.offset}" if exc.offset else "")
        msg = str(exc.args[0] if exc.args else exc).split(":", 1)[-1].strip()
        msg = msg.replace("\r", "\\r").replace("\n", "\\n")  # a quoted control character stays on the line
        raise GraphLoadError(f"{path}{where}: not valid {fmt.name}: {msg} (fix the file)") from None
    except (OSError, ValueError) as exc:
        raise GraphLoadError(f"{path}: cannot read ({exc})") from None


def parse_rdflib(graph, path: str | Path, fmt: str | None = None, *, error: type[RskError] = GraphLoadError):
    """Check `path`, then parse it with rdflib into `graph` (JSON-LD with its contexts inlined).
    Syntax errors propagate as rdflib raises them, for the caller to word; the triple budget is
    checked once parsed (the byte budget bounds what rdflib can hold)."""
    path = Path(path)
    data = check_file(path, fmt, error=error)
    if data is not None:
        graph.parse(data=data, format="json-ld", publicID=path.resolve().as_uri())
    else:
        graph.parse(path, format=fmt)
    if len(graph) > max_triples():
        raise error(f"{path}: holds over {max_triples():,} triples, the triple budget; raise "
                    "RSK_MAX_TRIPLES if you trust the file")
    return graph
