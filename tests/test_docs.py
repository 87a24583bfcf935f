"""Docs are tests: every `$ rsk ...` line in README.md and docs/*.md runs here, in order per file.

Conventions for the docs: commands sit in ```console blocks, one `$ rsk ...` per line; a trailing
`# exit N` states the expected exit code (default 0). Each file's commands run in one scratch
directory holding links to examples/, ontology/ and shapes/, so a command may use the output of an
earlier one. Lines that use ../shared/ skip where that folder is absent.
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
    commands = []
    for block in BLOCK.findall(path.read_text()):
        for line in block.splitlines():
            if not line.startswith("$ rsk"):
                continue
            text = line[2:]
            match = EXPECT.search(text)
            code = int(match.group(1)) if match else 0
            argv = shlex.split(text, comments=True)
            commands.append((argv[1:], code, text))
    return commands


def test_every_command_is_documented():
    documented = {argv[0] for path in DOC_FILES for argv, _, _ in doc_commands(path) if argv}
    registered = {c.name for c in app.registered_commands}
    assert registered - documented == set(), "commands without a runnable example in the docs"


@pytest.mark.slow
@pytest.mark.parametrize("doc", DOC_FILES, ids=lambda p: p.name)
def test_doc_commands_run(doc: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    commands = doc_commands(doc)
    if not commands:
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
    for argv, code, text in commands:
        if "../shared/" in text and not SHARED.exists():
            continue
        result = runner.invoke(app, argv)
        assert result.exit_code == code, f"{doc.name}: `{text}` exited {result.exit_code}:\n{result.output}"
