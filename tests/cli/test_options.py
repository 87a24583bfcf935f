"""One vocabulary of options: `--emit` (the one Emit enum) for every output format, `-o/--out` for
every output file, and the old spellings still working for one release with one warning line;
`rsk` keeps a command whose module fails to import, and says why when it is run."""
from __future__ import annotations

import json

import pytest
import typer
from typer.testing import CliRunner

from rsk.cli.common import Emit, emit_choices
from rsk.cli.main import COMMANDS, app, assemble

from ..conftest import ROOT

runner = CliRunner()
DEMO = str(ROOT / "examples" / "demo_graph.trig")
HUMAN = str(ROOT / "examples" / "demo_human.trig")
WITHOUT_OUTPUT = {"serve"}  # an endpoint: it writes no result and no file


def options(name: str) -> dict[str, object]:
    """Every option spelling of a command -> its click parameter (hidden ones too)."""
    import typer.main

    cmd = typer.main.get_command(app).commands[name]
    return {opt: p for p in cmd.params for opt in getattr(p, "opts", [])}


@pytest.mark.parametrize("name", [c[2] for c in COMMANDS])
def test_every_command_writing_output_takes_emit_and_out(name):
    if name in WITHOUT_OUTPUT:
        pytest.skip(f"rsk {name} writes no result and no file")
    opts = options(name)
    assert "--emit" in opts and "--out" in opts and "-o" in opts, sorted(opts)
    choices = [m.value for m in opts["--emit"].type_descriptor.annotation]
    assert choices and set(choices) <= {e.value for e in Emit}, choices  # values of the one Emit enum
    assert "--output" not in opts or opts["--output"].hidden
    assert "--format" not in opts or opts["--format"].hidden


def test_emit_choices_are_emit_values_in_order():
    ReasonEmit = emit_choices("ReasonEmit", "text", "json")
    assert [m.value for m in ReasonEmit] == ["text", "json"] and ReasonEmit.json == "json"
    with pytest.raises(ValueError):
        emit_choices("Bad", "text", "yaml")


def canonical(path) -> set:
    import pyoxigraph as ox

    ds = ox.Dataset(ox.parse(path=str(path), format=ox.RdfFormat.TRIG))
    ds.canonicalize(ox.CanonicalizationAlgorithm.UNSTABLE)
    return set(ds)


def warnings(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.startswith("rsk: warning:")]


@pytest.mark.parametrize("old, new", [
    (["info", DEMO, "--format", "json"], ["info", DEMO, "--emit", "json"]),
    (["sparql", DEMO, "ASK { ?s ?p ?o }", "--format", "json"], ["sparql", DEMO, "ASK { ?s ?p ?o }", "--emit", "json"]),
    (["stats", "-f", "json"], ["stats", "--emit", "json"]),
    (["parse", "wam grasp glass_cup", "--emit", "json", "--output", "{tmp}/p.json"],
     ["parse", "wam grasp glass_cup", "--emit", "json", "-o", "{tmp}/p.json"]),
])
def test_old_spellings_work_with_one_warning_line(old, new, tmp_path):
    fill = lambda argv: [a.replace("{tmp}", str(tmp_path)) for a in argv]  # noqa: E731
    got_new = runner.invoke(app, fill(new))
    assert got_new.exit_code == 0, got_new.output
    produced = (tmp_path / "p.json").read_text() if "{tmp}/p.json" in " ".join(new) else got_new.stdout
    got_old = runner.invoke(app, fill(old))
    assert got_old.exit_code == 0, got_old.output
    (line,) = warnings(got_old.stderr)
    assert "deprecated" in line and "next release" in line and ("--emit" in line or "--out" in line)
    assert warnings(got_new.stderr) == []
    again = (tmp_path / "p.json").read_text() if "{tmp}/p.json" in " ".join(new) else got_old.stdout
    assert again == produced


def test_both_spellings_at_once_is_a_usage_error():
    r = runner.invoke(app, ["info", DEMO, "--format", "json", "--emit", "text"])
    assert r.exit_code == 2 and "give --emit only" in r.output


def test_merge_takes_out_and_the_old_positional_target(tmp_path):
    new = runner.invoke(app, ["merge", DEMO, HUMAN, "-o", str(tmp_path / "new.trig")])
    assert new.exit_code == 0 and warnings(new.stderr) == [], new.output
    old = runner.invoke(app, ["merge", str(tmp_path / "old.trig"), DEMO, HUMAN])
    assert old.exit_code == 0 and len(warnings(old.stderr)) == 1, old.output
    assert canonical(tmp_path / "new.trig") == canonical(tmp_path / "old.trig")
    lone = runner.invoke(app, ["merge", DEMO])
    assert lone.exit_code == 2 and "-o/--out" in lone.output
    flat = runner.invoke(app, ["merge", DEMO, "-o", str(tmp_path / "flat.txt"), "--emit", "nt"])
    assert flat.exit_code == 2 and "--emit only says how to write a target file" in flat.output
    nt = runner.invoke(app, ["merge", DEMO, "-o", str(tmp_path / "flat.nt")])
    assert nt.exit_code == 0, nt.output
    r = runner.invoke(app, ["info", str(tmp_path / "flat.nt"), "--emit", "json"])
    assert json.loads(r.stdout)["clips"] == 57


def test_a_command_whose_module_fails_to_import_is_listed_and_says_why():
    target = typer.Typer(no_args_is_help=True)
    assemble(target, [("info", "info", "info"), ("no_such_module", "run", "ghost")])
    listing = runner.invoke(target, ["--help"])
    assert "ghost" in listing.output and "cannot load" in listing.output
    r = runner.invoke(target, ["ghost", "anything"])
    assert r.exit_code == 3
    assert r.stderr.startswith("rsk: error: `rsk ghost` cannot load (ModuleNotFoundError")
    assert "reinstall rsk" in r.stderr
