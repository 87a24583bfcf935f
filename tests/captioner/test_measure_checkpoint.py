"""tools/measure_checkpoint.py gives a checkpoint trained before the measurements existed what `rsk
train` measures now: the familiarity statistics and the calibration, from its own validation videos."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.conftest import ROOT

TOOL = ROOT / "tools" / "measure_checkpoint.py"


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    from typer.testing import CliRunner

    from rsk.captioner.synth import write_dataset
    from rsk.cli.main import app

    root = tmp_path_factory.mktemp("measure")
    data = root / "synth"
    write_dataset(data, videos=6, split="all", width=64, height=48)
    made = CliRunner().invoke(app, ["train", str(data), "--preset", "tiny", "--out", str(root / "model"),
                                    "--device", "cpu", "--epochs", "2", "-q"])
    assert made.exit_code == 0, made.output
    return data, root / "model" / "best.pt"


@pytest.mark.slow
def test_the_tool_measures_what_rsk_train_measured(trained, tmp_path):
    data, best = trained
    original = torch.load(best, weights_only=True)
    assert "familiarity" in original["info"] and "calibration" in original["info"]
    old = dict(original)
    old["info"] = {k: v for k, v in original["info"].items() if k not in ("familiarity", "calibration")}
    path = tmp_path / "old.pt"
    torch.save(old, path)
    run = subprocess.run([sys.executable, str(TOOL), str(path), str(data), "--features", str(tmp_path / "f")],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-2000:]
    info = torch.load(path, weights_only=True)["info"]
    want, got = original["info"]["familiarity"], info["familiarity"]
    assert got["clips"] == want["clips"]
    assert got["p50"] == pytest.approx(want["p50"], rel=1e-2) and got["p99"] == pytest.approx(want["p99"], rel=1e-2)
    assert np.allclose(got["weight"], want["weight"], atol=1e-3) and np.allclose(got["bias"], want["bias"], atol=1e-3)
    assert info["calibration"]["clips"] == original["info"]["calibration"]["clips"]
    assert (tmp_path / "old.onnx.zip").is_file()  # the ONNX form says what the .pt says


def test_a_dataset_without_the_validation_videos_is_refused(trained, tmp_path):
    _, best = trained
    other = tmp_path / "other"
    from rsk.captioner.synth import write_dataset

    write_dataset(other, videos=1, split="stream", width=64, height=48)
    run = subprocess.run([sys.executable, str(TOOL), str(best), str(other)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode != 0 and "validation video" in run.stderr and "not in the dataset" in run.stderr
