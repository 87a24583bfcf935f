"""`rsk train` and `rsk evaluate` through the CLI: exit codes and one-line messages."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from rsk.cli.main import app

runner = CliRunner()


def run(*argv: str):
    return runner.invoke(app, [str(a) for a in argv])


def test_train_missing_dataset(tmp_path):
    result = run("train", tmp_path / "nope", "--out", tmp_path / "m", "-q")
    assert result.exit_code == 3
    assert "not a folder" in result.output and result.output.count("\n") == 1


def test_train_unknown_preset_and_variant(tmp_path):
    result = run("train", tmp_path, "--preset", "huge", "--out", tmp_path / "m")
    assert result.exit_code == 2 and "unknown preset 'huge'" in result.output
    result = run("train", tmp_path, "--variant", "transformer", "--out", tmp_path / "m")
    assert result.exit_code == 2 and "unknown variant 'transformer'" in result.output
    typo = tmp_path / "typo.toml"
    typo.write_text("[train]\nextra = { slow_motoin = 2.5 }\n")  # would otherwise train without slow motion
    result = run("train", tmp_path, "--preset", typo, "--out", tmp_path / "m")
    assert result.exit_code == 2 and result.output.count("\n") == 1
    assert "unknown train extra option 'slow_motoin' (did you mean 'slow_motion'?)" in result.output
    typo.write_text("[train]\nextra = 2.5\n")
    result = run("train", tmp_path, "--preset", typo, "--out", tmp_path / "m")
    assert result.exit_code == 2 and "train extra must be a table" in result.output
    assert not (tmp_path / "m").exists()


def test_evaluate_wrong_kind_of_checkpoint(tmp_path):
    bad = tmp_path / "weights.pt"
    torch.save({"conv.weight": torch.zeros(2)}, bad)
    result = run("evaluate", tmp_path, "--checkpoint", bad)
    assert result.exit_code == 3
    assert "not an rsk captioner checkpoint" in result.output and result.output.count("\n") == 1
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    result = run("evaluate", tmp_path, "--checkpoint", text)
    assert result.exit_code == 3 and "not a readable torch checkpoint" in result.output


def test_evaluate_empty_variants_folder(tmp_path):
    result = run("evaluate", tmp_path, "--all-variants", tmp_path)
    assert result.exit_code == 3 and "no <variant>/best.pt" in result.output


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    from rsk.captioner.synth import write_dataset

    root = tmp_path_factory.mktemp("data") / "synth"
    write_dataset(root, videos=4, split="all", width=64, height=48)
    return root


@pytest.mark.slow
def test_train_then_evaluate_end_to_end(tiny_dataset, tmp_path):
    features = tmp_path / "features"
    out = tmp_path / "models"
    result = run("train", tiny_dataset, "--preset", "tiny", "--variant", "seq2seq-concat-att", "--variant", "seq2seq",
                 "--out", out, "--features", features, "-q")
    assert result.exit_code == 0, result.output
    assert (out / "seq2seq-concat-att" / "best.pt").is_file() and (out / "seq2seq" / "last.pt").is_file()
    again = run("train", tiny_dataset, "--preset", "tiny", "--variant", "seq2seq", "--out", out, "--features", features, "-q")
    assert again.exit_code == 2 and "--resume" in again.output
    page = tmp_path / "results.md"
    preds = tmp_path / "preds.jsonl"
    result = run("evaluate", tiny_dataset, "--all-variants", out, "--no-meteor", "--features", features,
                 "--markdown", page, "--predictions", preds, "-q")
    assert result.exit_code == 0, result.output
    rows = [line for line in result.output.splitlines() if line.startswith("| ")][1:]
    splits = {line.split("|")[1].strip() for line in rows}
    assert splits == {"stream", "unknown", "complex", "all"}
    assert "| seq2seq-concat-att |" in page.read_text()
    lines = [json.loads(x) for x in preds.read_text().splitlines()]
    assert {x["variant"] for x in lines} == {"seq2seq-concat-att", "seq2seq"}
    assert all(x["reference"] for x in lines)
    result = run("evaluate", tiny_dataset, "--checkpoint", out / "seq2seq" / "best.pt", "--split", "kitchen",
                 "--no-meteor", "--features", features)
    assert result.exit_code == 2 and "kitchen" in result.output
