"""Where training runs: device choice, autocast, and torchrun's data-parallel training equal to one process."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from rsk.captioner.distributed import World, autocast, select_device, world_from_env
from rsk.errors import UsageError

from ._media import ROOT


def test_device_selection():
    assert select_device("auto", cuda_available=False) == torch.device("cpu")
    assert select_device("cpu", cuda_available=True) == torch.device("cpu")
    assert select_device("auto", local_rank=3, cuda_available=True) == torch.device("cuda", 3)  # torchrun's GPU
    assert select_device("cuda", local_rank=1, cuda_available=True) == torch.device("cuda", 1)
    assert select_device("cuda:2", local_rank=1, cuda_available=True) == torch.device("cuda", 2)
    with pytest.raises(UsageError, match="no CUDA GPU is visible"):
        select_device("cuda", cuda_available=False)
    for bad in ("gpu", "cpu:1", "tpu"):
        with pytest.raises(UsageError, match="choose auto, cpu or cuda"):
            select_device(bad, cuda_available=True)
    if not torch.cuda.is_available():  # this machine: auto is the CPU
        assert select_device("auto") == torch.device("cpu")


def test_autocast_is_off_on_the_cpu():
    a = torch.randn(4, 4)
    with autocast(torch.device("cpu")):
        assert not torch.is_autocast_enabled("cpu")
        assert (a @ a).dtype == torch.float32
        lstm = torch.nn.LSTM(4, 4, batch_first=True)
        assert lstm(a[None])[0].dtype == torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU here: bf16 autocast is exercised on a GPU only")
def test_autocast_is_bf16_on_a_gpu():  # pragma: no cover - CPU machines
    device = select_device("cuda")
    a = torch.randn(4, 4, device=device)
    with autocast(device):
        assert (a @ a).dtype == torch.bfloat16


def test_world_shares_cover_each_global_batch_once():
    batch = list(range(7))
    parts = [World(rank, 3).share(batch) for rank in range(3)]
    assert parts == [[0, 3, 6], [1, 4], [2, 5]]
    assert World(0, 1).share(batch) == batch and World(0, 1).primary and not World(1, 3).primary
    assert World(2, 3).share([0, 1]) == []  # train() runs one clip at weight 0 then, to join the all-reduce
    assert World(0, 1).sum([1, 2.5]) == [1.0, 2.5]
    assert world_from_env() == (0, 1, 0)  # pytest is no torchrun worker


PRESET = """
[model]
hidden = 24
embed = 16
attn_dim = 16
feature_proj = 16
dropout = 0.0
max_len = 15

[train]
lr = 3e-3
batch_size = 5
epochs = 3
frame_stride = 15
clip_step = 15
patience = 0
val_fraction = 0.25
extra = { slow_motion = 2.0, attention_supervision = 0.3, label_smoothing = 0.1 }
"""


def rsk_train(nproc: int, data: Path, out: Path, features: Path, preset: Path, *extra: str) -> subprocess.CompletedProcess:
    args = ["train", str(data), "--preset", str(preset), "--out", str(out), "--features", str(features),
            "--device", "cpu", "-q", *extra]
    if nproc == 1:
        command = [sys.executable, "-m", "rsk.cli", *args]
    else:
        command = [shutil.which("torchrun", path=str(Path(sys.executable).parent)) or "torchrun",
                   "--nproc-per-node", str(nproc), "--master-port", str(29400 + os.getpid() % 500),
                   "-m", "rsk.cli", *args]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=env, timeout=900)


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


@pytest.mark.slow
def test_two_gloo_processes_train_the_model_one_process_trains(tmp_path: Path):
    """torchrun with two CPU processes (gloo) and the same global batch of 5 (shares of 3 and 2 clips):
    the same weights, validation losses and chosen epoch as one process, within float32 rounding
    (measured: 2.3e-6 after 3 epochs, 12 steps); only rank 0 wrote and reported. Resuming the two-process
    last.pt in one process continues the same run."""
    from rsk.captioner.synth import write_dataset

    data = tmp_path / "synth"
    write_dataset(data, videos=4, split="train", width=64, height=48)
    preset = tmp_path / "ddp.toml"
    preset.write_text(PRESET)
    features = tmp_path / "features"
    one = rsk_train(1, data, tmp_path / "one", features, preset)
    assert one.returncode == 0, one.stderr
    two = rsk_train(2, data, tmp_path / "two", features, preset)
    assert two.returncode == 0, two.stderr
    assert two.stdout.count("best.pt") == 1  # rank 0 reports for both
    a, b = weights(tmp_path / "one" / "last.pt"), weights(tmp_path / "two" / "last.pt")
    assert a.keys() == b.keys()
    diff = max(float((a[k].float() - b[k].float()).abs().max()) for k in a)
    assert diff < 1e-4, f"weights differ by {diff}"
    info_a = torch.load(tmp_path / "one" / "last.pt", weights_only=True)["info"]
    info_b = torch.load(tmp_path / "two" / "last.pt", weights_only=True)["info"]
    assert info_a["best_epoch"] == info_b["best_epoch"] and len(info_b["history"]) == 3
    for ha, hb in zip(info_a["history"], info_b["history"]):
        assert ha["train_loss"] == pytest.approx(hb["train_loss"], abs=1e-4)
        assert ha["val_loss"] == pytest.approx(hb["val_loss"], abs=1e-4)
    assert (tmp_path / "two" / "best.onnx.zip").is_file()  # the ONNX form, written once by rank 0

    # resume: two processes for 2 epochs, then one process for the third = one process for all 3
    part = rsk_train(2, data, tmp_path / "resumed", features, preset, "--epochs", "2")
    assert part.returncode == 0, part.stderr
    rest = rsk_train(1, data, tmp_path / "resumed", features, preset, "--resume")
    assert rest.returncode == 0, rest.stderr
    c = weights(tmp_path / "resumed" / "last.pt")
    assert max(float((a[k].float() - c[k].float()).abs().max()) for k in a) < 1e-4
