"""Docs are tests: every `$ rsk ...` line in README.md and docs/*.md runs here, in order per file,
and the output a doc shows is the output the command prints.

Conventions for the docs: commands sit in ```console blocks, one `$ rsk ...` per line; a trailing
`# exit N` states the expected exit code (default 0). The lines after a command, up to the next
`$ ` line or the end of the block, are its output (stdout and stderr as a terminal shows them),
compared line by line: a line `...` stands for any number of lines, and `...` inside a line for
any text (a time, a path). A command shown without output is run but its output is not checked.
Each file's commands run in one scratch directory holding links to examples/, ontology/ and
shapes/, so a command may use the output of an earlier one. Lines that use ../shared/ skip where
that folder is absent.
"""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rsk.cli.main import app

from .conftest import ROOT, SHARED

DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"```console\n(.*?)```", re.S)
EXPECT = re.compile(r"#\s*exit\s+(\d+)\s*$")


def doc_commands(path: Path) -> list[tuple[list[str], int, str]]:
    return [(argv, code, text) for argv, code, text, _ in doc_examples(path)]


def doc_examples(path: Path) -> list[tuple[list[str], int, str, list[str]]]:
    """(argv, expected exit code, the command line, the output lines shown) of every `$ rsk` line."""
    examples: list = []
    for block in BLOCK.findall(path.read_text()):
        current = None
        for line in block.splitlines():
            if line.startswith("$ "):
                current = None
                if line.startswith("$ rsk"):
                    text = line[2:]
                    match = EXPECT.search(text)
                    code = int(match.group(1)) if match else 0
                    argv = shlex.split(text, comments=True)
                    current = (argv[1:], code, text, [])
                    examples.append(current)
            elif current is not None:
                current[3].append(line)
    return examples


def shown_output_pattern(lines: list[str]) -> re.Pattern:
    """A pattern for the whole output: `...` alone is any lines, `...` in a line is any text."""
    parts = []
    for line in lines:
        if line.strip() == "...":
            parts.append(r"(?:[^\n]*\n)*?")
        else:
            parts.append(".*?".join(re.escape(piece) for piece in line.rstrip().split("...")) + r"\n")
    return re.compile("".join(parts))


def shown_output_matches(lines: list[str], output: str) -> bool:
    printed = "".join(line.rstrip() + "\n" for line in output.splitlines())
    return shown_output_pattern(lines).fullmatch(printed) is not None


@pytest.mark.parametrize("shown, printed, ok", [
    (["a", "b"], "a\nb\n", True),
    (["a", "b"], "a\nb\nc\n", False),
    (["a", "...", "d"], "a\nb\nc\nd\n", True),
    (["a", "..."], "a\nb\n", True),
    (["took ... s"], "took 1.5 s\n", True),
    (["took ... s"], "took 1.5 ms\n", False),
    (["x  y"], "x  y   \n", True),
])
def test_shown_output_matching(shown, printed, ok):
    assert shown_output_matches(shown, printed) is ok


def test_every_command_is_documented():
    documented = {argv[0] for path in DOC_FILES for argv, _, _ in doc_commands(path) if argv}
    registered = {c.name for c in app.registered_commands}
    assert registered - documented == set(), "commands without a runnable example in the docs"


@pytest.mark.slow
@pytest.mark.parametrize("doc", DOC_FILES, ids=lambda p: p.name)
def test_doc_commands_run(doc: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    if not doc_commands(doc):
        pytest.skip(f"{doc.name} shows no rsk command")
    work = tmp_path / "work"
    work.mkdir()
    for name in ("examples", "ontology", "shapes", "benchmarks"):
        if (ROOT / name).exists():
            (work / name).symlink_to(ROOT / name)
    if SHARED.exists():
        (tmp_path / "shared").symlink_to(SHARED)
    monkeypatch.chdir(work)
    runner = CliRunner()
    for argv, code, text, shown in doc_examples(doc):
        if "../shared/" in text and not SHARED.exists():
            continue
        result = runner.invoke(app, argv)
        assert result.exit_code == code, f"{doc.name}: `{text}` exited {result.exit_code}:\n{result.output}"
        if shown:
            assert shown_output_matches(shown, result.output), (
                f"{doc.name}: `{text}` printed\n{result.output}\nbut the doc shows\n" + "\n".join(shown))


def test_the_example_graphs_name_the_shipped_model():
    """The docs' example runs are the shipped checkpoint's (tools/make_demo_graph.py regenerates them
    when the checkpoint changes): every clip names the model by its file's hash."""
    from rsk.kb.graph.dynamic_graph import model_iri

    shipped = model_iri(ROOT / "captioner" / "checkpoints" / "rsk-seq2seq-concat-att.pt")
    for name in ("demo_graph.trig", "demo_human.trig"):
        named = set(re.findall(r"urn:rsk:model:[0-9a-f]{12}", (ROOT / "examples" / name).read_text()))
        assert named == {shipped}, f"examples/{name} names {sorted(named)}; run tools/make_demo_graph.py"
