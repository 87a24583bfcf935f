"""`rsk features`: parallel workers give the features one process gives, a killed run resumes, shards
are cut back to what the manifest records, and training reads the folder without recomputing."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rsk.captioner.backbone import load_backbone
from rsk.captioner.extraction import extract_dataset
from rsk.captioner.features import FeatureStore, load_labelled, writing
from rsk.errors import DatasetError, UsageError

from ._media import ROOT

BACKBONE = "efficientnet-lite0-s16"  # shipped as ONNX: no export in the tests


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    from rsk.captioner.synth import write_dataset

    root = tmp_path_factory.mktemp("extract") / "synth"
    write_dataset(root, videos=6, split="all", width=64, height=48)
    return root


def reference(dataset: Path, tmp_path: Path, step: int) -> FeatureStore:
    """The same features computed in this process, one video after another."""
    videos = [v.frames for v in load_labelled(dataset)]
    return FeatureStore.build(videos, load_backbone(BACKBONE), BACKBONE, tmp_path / "one", frame_step=step)


def assert_same_store(a: FeatureStore, b: FeatureStore) -> None:
    assert sorted(a.keys) == sorted(b.keys) and a.shape == b.shape and a.frame_step == b.frame_step
    for key in a.keys:
        np.testing.assert_allclose(np.asarray(a.video(key), np.float32), np.asarray(b.video(key), np.float32),
                                   rtol=1e-3, atol=1e-3)  # fp16 storage; onnxruntime on 1 or 2 threads


@pytest.mark.slow
def test_workers_store_what_one_process_stores(dataset: Path, tmp_path: Path):
    seen = []
    run = extract_dataset(dataset, tmp_path / "two", BACKBONE, frame_step=10, workers=2,
                          on_progress=lambda r: seen.append((r.frames, r.computed)))
    assert (run.videos, run.computed, run.skipped, run.workers) == (6, 6, 0, 2)
    assert run.frames == run.frames_total == sum(len(range(0, v.n_frames, 10)) for v in load_labelled(dataset))
    assert seen[-1] == (run.frames, 6) and run.frames_per_second > 0
    two = FeatureStore(tmp_path / "two")
    assert len({e["file"] for e in two.index["videos"].values()}) == 2  # one shard per worker
    assert_same_store(two, reference(dataset, tmp_path, 10))
    again = extract_dataset(dataset, tmp_path / "two", BACKBONE, frame_step=10, workers=2)
    assert (again.computed, again.skipped, again.frames) == (0, 6, 0)
    only = extract_dataset(dataset, tmp_path / "eval", BACKBONE, frame_step=10, workers=1, splits=["stream"])
    assert only.videos == only.computed == 1


def test_bad_requests(dataset: Path, tmp_path: Path):
    for kwargs, message in (({"workers": 0}, "--workers 0"), ({"frame_step": 0}, "--frame-step 0"),
                            ({"device": "tpu"}, "--device tpu"), ({"splits": ["nope"]}, r"split\(s\) nope")):
        with pytest.raises(UsageError, match=message):
            extract_dataset(dataset, tmp_path / "f", BACKBONE, **kwargs)
    with pytest.raises(UsageError, match="unknown backbone"):
        extract_dataset(dataset, tmp_path / "f", "vgg")
    with writing(tmp_path / "busy"):  # another writer holds the folder
        with pytest.raises(UsageError, match="another process is writing features here"):
            extract_dataset(dataset, tmp_path / "busy", BACKBONE, frame_step=50)
    extract_dataset(dataset, tmp_path / "s8", BACKBONE, frame_step=50, splits=["stream"])
    with pytest.raises(DatasetError, match="not 'efficientnet-lite0-s8' every 50"):
        extract_dataset(dataset, tmp_path / "s8", "efficientnet-lite0-s8", frame_step=50)


def test_torn_shard_tails_are_cut_and_unknown_shards_removed(dataset: Path, tmp_path: Path):
    out = tmp_path / "f"
    extract_dataset(dataset, out, BACKBONE, frame_step=50, workers=1, splits=["stream", "unknown"])
    (shard,) = out.glob("shard-*.f16")
    size = shard.stat().st_size
    with open(shard, "ab") as fh:  # what a writer killed in the middle of a video leaves
        fh.write(b"\x00" * 1000)
    (out / "shard-orphan-w0-001.f16").write_bytes(b"\x00" * 10)
    run = extract_dataset(dataset, out, BACKBONE, frame_step=50, workers=1, splits=["stream", "unknown"])
    assert run.computed == 0 and shard.stat().st_size == size
    assert not (out / "shard-orphan-w0-001.f16").exists()


def features_command(dataset: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "rsk.cli", "features", str(dataset), "--out", str(out), "--frame-step", "1",
            "--preset", "shipped", "-q", *extra]


@pytest.mark.slow
def test_a_killed_run_resumes_where_it_stopped(dataset: Path, tmp_path: Path):
    """SIGKILL to the whole process group (parent and workers) once some videos are recorded: the rerun
    computes only the others, and the folder then equals one written in one go."""
    out = tmp_path / "killed"
    proc = subprocess.Popen(features_command(dataset, out, "--workers", "2"), cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    recorded = 0
    deadline = time.monotonic() + 600
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            index = out / "index.json"
            if index.is_file():
                recorded = len(json.loads(index.read_text())["videos"])
                if recorded >= 1:
                    break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert 1 <= recorded < 6, "the run finished before it could be killed; the test needs a slower dataset"
    kept = json.loads((out / "index.json").read_text())["videos"]
    result = subprocess.run(features_command(dataset, out, "--workers", "2"), cwd=ROOT, capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    assert f"{6 - len(kept)} computed" in result.stdout and f"{len(kept)} already there" in result.stdout
    store = FeatureStore(out)
    assert all(store.index["videos"][k] == e for k, e in kept.items())  # finished videos untouched
    assert_same_store(store, reference(dataset, tmp_path, 1))


@pytest.mark.slow
def test_training_reads_the_folder_without_recomputing(dataset: Path, tmp_path: Path):
    from typer.testing import CliRunner

    from rsk.cli.main import app

    runner = CliRunner()
    out = tmp_path / "features"
    made = runner.invoke(app, ["features", str(dataset), "--out", str(out), "--preset", "tiny", "--workers", "2", "-q"])
    assert made.exit_code == 0, made.output
    assert "6 computed" in made.output
    stamp = (out / "index.json").stat().st_mtime_ns
    trained = runner.invoke(app, ["train", str(dataset), "--preset", "tiny", "--features", str(out), "--out",
                                  str(tmp_path / "model"), "--device", "cpu", "-q"])
    assert trained.exit_code == 0, trained.output
    assert (out / "index.json").stat().st_mtime_ns == stamp  # nothing computed again
    scored = runner.invoke(app, ["evaluate", str(dataset), "--checkpoint", str(tmp_path / "model" / "best.pt"),
                                 "--features", str(out), "--no-meteor", "-q"])
    assert scored.exit_code == 0, scored.output
    assert (out / "index.json").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_iit_v2c_features_train_and_evaluate(tmp_path: Path):
    """The IIT-V2C layout (train.txt / test.txt and a frames folder per clip, the real format of the
    fixture): each clip becomes a 30-frame video, then the same features / train / evaluate path."""
    from typer.testing import CliRunner

    from rsk.cli.main import app

    root = Path(__file__).parent / "fixtures" / "iit_v2c"
    videos = load_labelled(root)
    assert [(v.key, v.split, v.n_frames) for v in videos][:1] == [("P28_cam02_P28_sandwich_12", "train", 30)]
    assert [v.split for v in videos].count("test") == 1
    first = videos[0]
    assert first.segments == ((0, 29, "righthand scoop butter"),)
    assert first.frames.read([0, 29]).shape == (2, 6, 8, 3)  # 4 frames drawn evenly to 30: the first and last
    runner = CliRunner()
    out = tmp_path / "features"
    made = runner.invoke(app, ["features", str(root), "--out", str(out), "--preset", "tiny", "--workers", "1", "-q"])
    assert made.exit_code == 0, made.output
    assert "features of 4 videos" in made.output
    trained = runner.invoke(app, ["train", str(root), "--preset", "tiny", "--features", str(out), "--out",
                                  str(tmp_path / "model"), "-q"])
    assert trained.exit_code == 0, trained.output
    scored = runner.invoke(app, ["evaluate", str(root), "--checkpoint", str(tmp_path / "model" / "best.pt"),
                                 "--features", str(out), "--no-meteor", "-q"])
    assert scored.exit_code == 0, scored.output
    assert "| test |" in scored.output


@pytest.mark.parametrize("text, words", [
    ("{not json", "not a valid index"),
    ("[" * 100_000 + "]" * 100_000, "not a valid index"),
    ('{"backbone": "b", "frame_step": 1}', "no 'videos' table"),
    ('{"backbone": "b", "frame_step": 1, "feature_shape": [1280, "x", 1], "videos": {}}', "feature_shape"),
    ('{"backbone": "b", "frame_step": 1, "videos": {"v": {"file": "../../etc/passwd", "frames": 3}}}', "video 'v'"),
    ('{"backbone": "b", "frame_step": 1, "videos": {"v": {"file": "shard-a.f16", "frames": -1}}}', "video 'v'"),
])
def test_a_damaged_feature_index_is_one_error(tmp_path, text, words):
    """Issue 18 audit: index.json is read back from a cache folder; damage was a traceback (JSONDecodeError,
    KeyError, RecursionError), and a shard named outside the folder would have been memory-mapped."""
    from rsk.captioner.features import INDEX, FeatureStore, Manifest
    from rsk.errors import DatasetError

    (tmp_path / INDEX).write_text(text)
    with pytest.raises(DatasetError, match=words):
        FeatureStore(tmp_path)
    with pytest.raises(DatasetError, match=words):
        Manifest(tmp_path, "b", 1)
