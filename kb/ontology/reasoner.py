"""HermiT over one or more OWL files: consistency, unsatisfiable classes, inferred subsumptions.

    report = check([Path("ontology/robot_semantics.owl")]); report.consistent, report.unsatisfiable

owlready2 loads the files into a fresh in-memory World (its RDF/XML parser is fast and it knows
where the HermiT jar lives); the World is written as N-Triples without owl:imports (resolved
offline here, never fetched) and HermiT's command line classifies it in a JVM tuned for a short
run. When HermiT finds the ontology inconsistent, Pellet's `explain` (also bundled with owlready2)
names one set of axioms and individuals that causes it. Reports are cached by the content hash of
every input, so a repeat run starts neither owlready2 nor Java.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Iterator

from rsk.errors import OntologyLoadError, ReasonerError
from rsk.kb import resources
from rsk.kb.cachefile import is_number, read_json, write_atomic
from rsk.kb.safe_parse import allowed_local, check_file
from rsk.kb.ontology.names import local_name  # noqa: F401 - re-exported for the fast `rsk reason` path

# Bumped whenever the report's meaning or the axioms fed to HermiT change, so old cache entries die.
CACHE_VERSION = "reason-3"
DEFAULT_TIMEOUT = 120.0
JAVA_INSTALL_HINT = "install Java with `apt-get install -y default-jre-headless`"
# A short run: the C1 compiler alone and the serial collector halve the JVM's own CPU time here.
JVM_FLAGS = ["-Xmx2g", "-XX:+UseSerialGC", "-XX:TieredStopAtLevel=1", "-XX:-UsePerfData"]

OWL_THING = "http://www.w3.org/2002/07/owl#Thing"
OWL_NOTHING = "http://www.w3.org/2002/07/owl#Nothing"
RDFS_SUBCLASS = "http://www.w3.org/2000/01/rdf-schema#subClassOf"
OWL_EQUIVALENT = "http://www.w3.org/2002/07/owl#equivalentClass"

_IMPORT_PATTERNS = [
    re.compile(rb"""<(?:\w+:)?imports\s+rdf:resource\s*=\s*["']([^"']+)["']"""),  # RDF/XML
    re.compile(rb"<http://www\.w3\.org/2002/07/owl#imports>\s*<([^>]+)>"),  # N-Triples
    re.compile(rb"owl:imports\s+<([^>]+)>"),  # Turtle
    re.compile(rb"Import\(\s*<([^>]+)>\s*\)"),  # functional syntax
]
_ONTOLOGY_IRI = re.compile(rb"""<(?:\w+:)?Ontology\s+rdf:about\s*=\s*["']([^"']+)["']""")
_HERMIT_LINE = re.compile(r"^(SubClassOf|EquivalentClasses)\(\s*((?:<[^>]+>\s*)+)\)\s*$", re.M)
_NT_CLASS_AXIOM = re.compile(
    r"^<([^>]+)> <(" + re.escape(RDFS_SUBCLASS) + "|" + re.escape(OWL_EQUIVALENT) + r")> <([^>]+)> \.$", re.M
)


@dataclass(frozen=True)
class ReasonerReport:
    """What HermiT concluded about the inputs; a problem found is a result, not an exception."""

    inputs: tuple[str, ...]
    consistent: bool
    unsatisfiable: tuple[str, ...] = ()  # IRIs of classes equivalent to owl:Nothing
    inferred: tuple[tuple[str, str], ...] = ()  # (sub, super): direct subsumptions not asserted
    explanation: tuple[str, ...] = ()  # axioms of one justification of an inconsistency
    culprits: tuple[str, ...] = ()  # individuals named in that justification
    classes: int = 0
    seconds: float = 0.0  # reasoning time of the run that produced the report
    cached: bool = False
    reasoner: str = "HermiT"
    cache_key: str = field(default="", compare=False)

    @property
    def coherent(self) -> bool:
        return self.consistent and not self.unsatisfiable

    @property
    def ok(self) -> bool:
        return self.coherent

    def to_dict(self) -> dict:
        data = asdict(self)
        data["inferred"] = [list(pair) for pair in self.inferred]
        data["ok"] = self.ok
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "ReasonerReport":
        data = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        for key in ("inputs", "unsatisfiable", "explanation", "culprits"):
            data[key] = tuple(data.get(key, ()))
        data["inferred"] = tuple(tuple(pair) for pair in data.get("inferred", ()))
        return cls(**data)


def cache_dir() -> Path:
    return Path(os.environ.get("RSK_CACHE_DIR") or Path.home() / ".cache" / "rsk") / "reason"


def check(
    paths: list[Path] | None = None,
    timeout: float = DEFAULT_TIMEOUT,
    *,
    use_cache: bool = True,
    explain: bool = True,
) -> ReasonerReport:
    """Reason over the given OWL files together (the bundled ontology when None).

    Raises OntologyLoadError when a file is missing, malformed or imports something unreachable
    offline, ReasonerError when Java is missing or HermiT fails or runs past `timeout` seconds.
    """
    with _inputs(paths) as files:
        sources = [_read(p) for p in files]
        imports = _resolve_imports(files, sources)
        key = _cache_key(sources, imports, explain)
        if use_cache:
            hit = _cache_get(key)
            if hit is not None:
                return replace(hit, inputs=tuple(str(p) for p in files))  # same content, maybe another path
        report = _reason(files, imports, timeout, explain, key)
    if use_cache:
        _cache_put(key, report)
    return report


def cached(paths: list[Path] | None = None) -> ReasonerReport | None:
    """The cached report for these inputs, or None; never loads an ontology nor starts Java."""
    with _inputs(paths) as files:
        sources = [_read(p) for p in files]
        hit = _cache_get(_cache_key(sources, _resolve_imports(files, sources)))
        return None if hit is None else replace(hit, inputs=tuple(str(p) for p in files))


# --- inputs and imports ---------------------------------------------------------------------------

@contextlib.contextmanager
def _inputs(paths: list[Path] | None) -> Iterator[list[Path]]:
    if paths:
        yield [Path(p) for p in paths]
        return
    with resources.ontology_file() as bundled:
        yield [bundled]


def _read(path: Path) -> bytes:
    if path.is_file():
        check_file(path, error=OntologyLoadError)  # bytes, entities, nesting bounded before owlready2
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise OntologyLoadError(f"{path}: no such file (give the path of an OWL file)") from None
    except IsADirectoryError:
        raise OntologyLoadError(f"{path}: is a directory, not an OWL file") from None
    except OSError as exc:
        raise OntologyLoadError(f"{path}: cannot read ({exc.strerror})") from None


def _declared_iris(source: bytes) -> list[str]:
    return [m.decode() for m in _ONTOLOGY_IRI.findall(source)]


def _import_iris(source: bytes) -> list[str]:
    found: list[str] = []
    for pattern in _IMPORT_PATTERNS:
        found += [m.decode() for m in pattern.findall(source)]
    return list(dict.fromkeys(found))


def _resolve_imports(files: list[Path], sources: list[bytes]) -> dict[str, Path]:
    """Every owl:imports IRI (transitively) -> a local file; no network, ever."""
    declared = {iri.rstrip("#/"): path for path, src in zip(files, sources) for iri in _declared_iris(src)}
    resolved: dict[str, Path] = {}
    todo = list(zip(files, sources))
    while todo:
        path, source = todo.pop()
        for iri in _import_iris(source):
            if iri in resolved:
                continue
            target = _locate(iri, path, declared)
            if target is None:
                raise OntologyLoadError(
                    f"{path}: owl:imports <{iri}> cannot be resolved offline; download it and pass it "
                    f"with another --ontology, or remove the import"
                )
            resolved[iri] = target
            if target not in files:
                todo.append((target, _read(target)))
    return resolved


def _locate(iri: str, importer: Path, declared: dict[str, Path]) -> Path | None:
    if iri.rstrip("#/") in declared:
        return declared[iri.rstrip("#/")]
    bundled = resources.offline_location(iri)
    if bundled is not None:
        return Path(str(bundled))
    if iri.startswith("file:"):
        candidate = Path(iri[len("file://"):] if iri.startswith("file://") else iri[len("file:"):])
    elif "://" in iri or iri.startswith("urn:"):
        return None
    else:
        candidate = importer.parent / iri
    if not candidate.is_file():
        return None
    if not allowed_local(candidate):  # an untrusted ontology must not read any local file it names
        raise OntologyLoadError(
            f"{importer}: owl:imports <{iri}> reads a local file; pass it with another --ontology, "
            f"or allow its folder with `rsk --allow-imports DIR reason ...`"
        )
    return candidate


# --- cache ----------------------------------------------------------------------------------------

def _cache_key(sources: list[bytes], imports: dict[str, Path], explain: bool = True) -> str:
    digest = hashlib.sha256(f"{CACHE_VERSION} explain={explain}".encode())
    for source in sources:
        digest.update(hashlib.sha256(source).digest())
    for iri in sorted(imports):
        digest.update(iri.encode())
        digest.update(hashlib.sha256(imports[iri].read_bytes()).digest())
    return digest.hexdigest()


def _cache_get(key: str) -> ReasonerReport | None:
    """The cached report, or None when it is missing, damaged or not a report (a cache file is
    untrusted input: anything but the layout `to_dict` writes means HermiT runs again)."""
    data = read_json(cache_dir() / f"{key}.json")
    if not _valid_report(data):
        return None
    return replace(ReasonerReport.from_dict(data), cached=True, cache_key=key)


def _valid_report(data) -> bool:
    def texts(name: str) -> bool:
        value = data.get(name, [])
        return isinstance(value, list) and all(isinstance(v, str) for v in value)

    return (isinstance(data, dict) and isinstance(data.get("consistent"), bool) and isinstance(data.get("inputs"), list)
            and all(texts(k) for k in ("inputs", "unsatisfiable", "explanation", "culprits"))
            and isinstance(data.get("inferred", []), list)
            and all(isinstance(p, list) and len(p) == 2 and all(isinstance(v, str) for v in p)
                    for p in data.get("inferred", []))
            and isinstance(data.get("classes", 0), int) and not isinstance(data.get("classes", 0), bool)
            and is_number(data.get("seconds", 0.0)) and isinstance(data.get("reasoner", ""), str))


def _cache_put(key: str, report: ReasonerReport) -> None:
    """Best effort: a read-only home only costs the next run its speed."""
    directory = cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        write_atomic(directory / f"{key}.json", json.dumps(report.to_dict()).encode())
    except OSError:
        pass


# --- loading with owlready2 -----------------------------------------------------------------------

def _load_world(files: list[Path], imports: dict[str, Path]):
    import owlready2

    world = owlready2.World()  # in memory: no quadstore file is ever written
    loaded: set[Path] = set()
    # imported ontologies first, under their IRIs, so owlready2 finds them loaded and fetches nothing
    for iri, path in sorted(imports.items(), key=lambda item: item[1] in files):
        if path.resolve() in loaded:
            continue
        _parse_into(world, iri, path)
        loaded.add(path.resolve())
    for path in files:
        if path.resolve() not in loaded:
            _parse_into(world, f"file://{path.resolve()}", path)
            loaded.add(path.resolve())
    return world


def _parse_into(world, iri: str, path: Path) -> None:
    import owlready2

    sink = io.StringIO()
    try:
        with contextlib.redirect_stderr(sink):  # owlready2 prints parser tracebacks itself
            if _looks_like_rdfxml(path):
                with path.open("rb") as fileobj:
                    world.get_ontology(iri).load(fileobj=fileobj)
            else:
                world.get_ontology(iri).load(fileobj=io.BytesIO(_to_ntriples(path)), format="ntriples")
    except owlready2.OwlReadyOntologyParsingError as exc:
        raise OntologyLoadError(_syntax_message(path, exc)) from None


def _looks_like_rdfxml(path: Path) -> bool:
    if path.suffix.lower() in (".owl", ".rdf", ".xml", ".owx"):
        return True
    with path.open("rb") as f:
        head = f.read(4096)
    return head.lstrip().startswith(b"<?xml") or b"<rdf:RDF" in head


def _to_ntriples(path: Path) -> bytes:
    """Turtle and other non-XML syntaxes go through rdflib, which owlready2 then reads as N-Triples."""
    import rdflib

    graph = rdflib.Graph()
    try:
        graph.parse(path)
    except Exception as exc:  # rdflib raises a different type per syntax
        line, why = getattr(exc, "lines", None), getattr(exc, "_why", None)
        if isinstance(line, int) and why:  # Turtle / N3 (0-based line)
            raise OntologyLoadError(f"{path}:{line + 1}: {why}; check the syntax") from None
        raise OntologyLoadError(f"{path}: cannot parse ({_first_line(exc)}); check the syntax") from None
    return graph.serialize(format="nt", encoding="utf-8")


def _syntax_message(path: Path, exc: Exception) -> str:
    cause = exc
    while cause is not None and getattr(cause, "lineno", None) is None:
        cause = cause.__cause__ or cause.__context__
    line = getattr(cause, "lineno", None)
    col = getattr(cause, "offset", None)
    if line is not None:
        detail = str(cause).split(":")[0]
        return (f"{path}:{line}:{col}: not well-formed RDF/XML ({detail}); fix the file or "
                f"re-export it from Protégé")
    match = re.search(r"line (\d+), column (\d+)", str(exc))
    if match:
        return (f"{path}:{match[1]}:{match[2]}: not well-formed RDF/XML; fix the file or re-export "
                f"it from Protégé")
    return f"{path}: cannot parse ({_first_line(exc)}); fix the file or re-export it from Protégé"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:300]


# --- running the reasoners ------------------------------------------------------------------------

def _java() -> str:
    java = os.environ.get("RSK_JAVA") or shutil.which("java")
    if not java or not Path(java).exists():
        raise ReasonerError(f"Java not found: HermiT needs a Java runtime; {JAVA_INSTALL_HINT}")
    return java


def _reason(files: list[Path], imports: dict[str, Path], timeout: float, explain: bool,
            key: str) -> ReasonerReport:
    java = _java()
    world = _load_world(files, imports)
    from owlready2.base import owl_imports
    from owlready2.reasoning import _HERMIT_CLASSPATH, _PELLET_CLASSPATH

    names = ", ".join(p.name for p in files)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="rsk-reason-") as tmp:
        nt = Path(tmp) / "input.nt"
        with nt.open("wb") as out:
            # no owl:imports for HermiT's OWL API to chase on the network: their triples are here
            world.save(out, format="ntriples", filter=lambda graph, s, p, o, d: p != owl_imports)
        text = nt.read_text(encoding="utf-8")
        # datatypes outside the OWL 2 datatype map (common in foreign files) are treated as opaque
        # instead of stopping HermiT
        cmd = [java, *JVM_FLAGS, "-cp", _HERMIT_CLASSPATH, "org.semanticweb.HermiT.cli.CommandLine",
               "-c", "--ignoreUnsupportedDatatypes", nt.as_uri()]
        output = _run_java(cmd, timeout, f"HermiT on {names}")
        inputs = tuple(str(p) for p in files)
        if "InconsistentOntologyException" in output or "Inconsistent ontology" in output:
            remaining = max(5.0, timeout - (time.perf_counter() - start))
            explanation = _pellet_explain(java, _PELLET_CLASSPATH, nt, remaining) if explain else ()
            return ReasonerReport(
                inputs=inputs, consistent=False, explanation=explanation,
                culprits=_culprits(explanation), classes=_count_classes(text),
                seconds=round(time.perf_counter() - start, 3), cache_key=key,
            )
        if not _HERMIT_LINE.search(output) and ("Exception" in output or "pear-shaped" in output):
            raise ReasonerError(f"HermiT failed on {names}: {_java_error(output)}")
    unsat, inferred = _interpret(output, text)
    return ReasonerReport(
        inputs=inputs, consistent=True, unsatisfiable=unsat, inferred=inferred,
        classes=_count_classes(text), seconds=round(time.perf_counter() - start, 3), cache_key=key,
    )


def _run_java(cmd: list[str], timeout: float, what: str) -> str:
    try:
        proc = subprocess.run(cmd, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise ReasonerError(
            f"{what} ran past the {timeout:g} s time-out; raise --timeout or reason over a smaller ontology"
        ) from None
    except OSError as exc:
        raise ReasonerError(f"cannot start Java ({exc.strerror}); {JAVA_INSTALL_HINT}") from None
    output = proc.stdout.decode("utf-8", "replace") + proc.stderr.decode("utf-8", "replace")
    if proc.returncode not in (0, 1) or ("OutOfMemoryError" in output):
        raise ReasonerError(f"{what} failed (exit {proc.returncode}): {_java_error(output)}")
    return output


def _java_error(output: str) -> str:
    for line in output.splitlines():
        line = line.strip()
        if line and not line.startswith("at "):
            return line[:300]
    return "no output"


def _interpret(output: str, nt_text: str) -> tuple[tuple[str, ...], tuple[tuple[str, str], ...]]:
    unsat: set[str] = set()
    derived: set[tuple[str, str]] = set()
    for relation, iris in _HERMIT_LINE.findall(output):
        members = re.findall(r"<([^>]+)>", iris)
        if relation == "SubClassOf":
            derived.add((members[0], members[1]))
        elif OWL_NOTHING in members:
            unsat.update(m for m in members if m != OWL_NOTHING)
        else:
            derived.update((a, b) for a in members for b in members if a != b)
    told = _told_closure(nt_text)
    inferred = sorted(
        (a, b) for a, b in derived
        if b != OWL_THING and a not in unsat and b not in told.get(a, ()) and a != b
    )
    return tuple(sorted(unsat)), tuple(inferred)


def _told_closure(nt_text: str) -> dict[str, set[str]]:
    """Named superclasses of each class by asserted subClassOf / equivalentClass alone."""
    parents: dict[str, set[str]] = {}
    for sub, pred, sup in _NT_CLASS_AXIOM.findall(nt_text):
        parents.setdefault(sub, set()).add(sup)
        if pred == OWL_EQUIVALENT:
            parents.setdefault(sup, set()).add(sub)
    closure: dict[str, set[str]] = {}

    def ancestors(cls: str, seen: set[str]) -> set[str]:
        if cls in closure:
            return closure[cls]
        result: set[str] = set()
        for parent in parents.get(cls, ()):
            if parent in seen:
                continue
            result.add(parent)
            result |= ancestors(parent, seen | {parent})
        closure[cls] = result
        return result

    for cls in list(parents):
        ancestors(cls, {cls})
    return closure


def _count_classes(nt_text: str) -> int:
    return len(set(re.findall(
        r"^<([^>]+)> <http://www\.w3\.org/1999/02/22-rdf-syntax-ns#type> "
        r"<http://www\.w3\.org/2002/07/owl#Class> \.$", nt_text, re.M)))


def _pellet_explain(java: str, classpath: str, nt: Path, timeout: float) -> tuple[str, ...]:
    """One justification of the inconsistency, as Pellet prints its axioms (best effort)."""
    cmd = [java, *JVM_FLAGS, "-cp", classpath, "pellet.Pellet", "explain", "--ignore-imports", str(nt)]
    try:
        proc = subprocess.run(cmd, capture_output=True, timeout=timeout)
    except (subprocess.TimeoutExpired, OSError):
        return ()
    lines = proc.stdout.decode("utf-8", "replace").splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.startswith("Explanation"))
    except StopIteration:
        return ()
    axioms: list[str] = []
    for line in lines[start + 1:]:
        if not line.strip():
            if axioms:
                break
            continue
        if re.match(r"^\d+\)", line) and axioms:
            break  # only the first justification
        head, body = line[:5], line[5:]
        if head.strip(" )0123456789") == "" and body and not body.startswith(" "):
            axioms.append(body.strip())
        elif axioms:
            axioms[-1] += " " + line.strip()
    return tuple(axioms)


_TBOX_WORDS = {"subClassOf", "equivalentTo", "inverseOf", "subPropertyOf", "domain", "range",
               "disjointWith", "Functional", "Transitive", "Symmetric"}


def _culprits(axioms: tuple[str, ...]) -> tuple[str, ...]:
    """Individuals named by ABox axioms (`x type C`, `x p y`) of a justification."""
    found: list[str] = []
    for axiom in axioms:
        parts = axiom.split()
        if len(parts) != 3 or parts[1] in _TBOX_WORDS or not parts[1][:1].islower():
            continue
        found.append(parts[0])
        if parts[1] != "type":
            found.append(parts[2])
    return tuple(dict.fromkeys(found))
