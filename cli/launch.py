"""The `rsk` console script: runs a plain `rsk reason` without loading the CLI framework.

    rsk reason          # cached: ~0.1 s of CPU, no typer, no owlready2, no Java

Importing typer (and the pydantic it pulls in) costs about 0.3 s of CPU: three times what a cached
`rsk reason` needs, and a fifth of a cold one. So `rsk reason` with the options it documents is
parsed strictly here and calls the same library function and renderer as `rsk.cli.reason`;
anything else (other commands, --help, --debug, --no-cache, an unexpected option) goes to the typer
app in rsk.cli.main, which handles it as usual.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def main() -> None:
    code = fast_path(sys.argv[1:])
    if code is not None:
        sys.exit(code)
    from rsk.cli.main import app

    app()


def fast_path(argv: list[str]) -> int | None:
    """Run `rsk reason ...` and return its exit code; None when the typer CLI should handle argv."""
    if argv[:1] != ["reason"]:
        return None
    paths: list[Path] = []
    fmt, show_inferred, timeout = "text", False, None
    args = iter(argv[1:])
    for arg in args:
        if arg in ("--ontology", "--emit", "--timeout"):  # the old --format/-f goes to typer, which warns
            value = next(args, None)
            if value is None or value.startswith("-"):
                return None
            if arg == "--ontology":
                paths.append(Path(value))
            elif arg == "--timeout":
                try:
                    timeout = float(value)
                except ValueError:
                    return None
                if timeout < 1.0:
                    return None
            else:
                fmt = value
        elif arg == "--show-inferred":
            show_inferred = True
        else:
            return None  # --help, --no-cache, a typo: typer explains it
    if fmt not in ("text", "json"):
        return None
    from rsk.errors import RskError
    from rsk.kb.ontology.reasoner import DEFAULT_TIMEOUT, check

    try:
        report = check(paths or None, timeout=timeout or DEFAULT_TIMEOUT)
    except RskError as exc:  # as rsk.cli.common.command does
        sys.stderr.write(f"rsk: error: {exc}\n")
        return exc.exit_code
    text = json.dumps(report.to_dict(), indent=2) if fmt == "json" else render_text(report, show_inferred)
    sys.stdout.write(text + "\n")
    return 0 if report.ok else 1


def render_text(report, show_inferred: bool) -> str:
    """The text form of a ReasonerReport (shared with rsk.cli.reason)."""
    source = "cached" if report.cached else f"HermiT {report.seconds:.2f} s"
    lines = [f"inputs: {', '.join(report.inputs)}",
             f"consistent: {'yes' if report.consistent else 'no'} ({source})"]
    if not report.consistent:
        if report.culprits:
            lines.append("offending individuals: " + ", ".join(report.culprits))
        if report.explanation:
            lines.append("cause (one set of axioms that cannot all hold):")
            lines += [f"  {axiom}" for axiom in report.explanation]
        else:
            lines.append("cause: not explained (Pellet's explanation failed); try a smaller input")
        return "\n".join(lines)
    lines.append(f"classes: {report.classes}")

    def local_name(iri: str) -> str:  # rdflib is imported only when a name is shown
        from rsk.kb.rdf import local_name as name

        return name(iri)

    lines.append(f"unsatisfiable classes: {len(report.unsatisfiable)}")
    lines += [f"  {local_name(iri)}  <{iri}>" for iri in report.unsatisfiable]
    lines.append(f"inferred subsumptions: {len(report.inferred)}")
    if show_inferred:
        lines += [f"  {local_name(sub)} SubClassOf {local_name(sup)}" for sub, sup in report.inferred]
    return "\n".join(lines)
