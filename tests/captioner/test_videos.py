"""captioner.videos: checkpoints over video files, the clips `rsk caption --tail` stores, the contact sheet."""
from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from rsk.captioner.model import default_checkpoint
from rsk.captioner.videos import caption_checkpoints, checkpoint_paths, contact_sheet
from rsk.cli.main import app
from rsk.errors import CheckpointError, UsageError
from tests.captioner._media import sentence_checkpoint, write_video


@pytest.fixture(scope="module")
def media(tmp_path_factory):
    root = tmp_path_factory.mktemp("videos")
    ckpt = sentence_checkpoint(root / "a" / "best.pt", "wam grasp glass_cup")
    (root / "b").mkdir()
    shutil.copy(ckpt, root / "b" / "best.pt")
    return {"root": root, "video": write_video(root / "v.mp4", n=50), "a": ckpt, "b": root / "b" / "best.pt"}


def test_the_clips_are_those_rsk_caption_stores(media):
    [run] = caption_checkpoints([media["video"]], [media["a"]], tail=True)
    result = CliRunner().invoke(app, ["caption", str(media["video"]), "--checkpoint", str(media["a"]), "--tail",
                                      "--emit", "jsonl", "--no-progress"])
    assert result.exit_code == 0, result.output
    stored = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [(c.start_frame, c.end_frame, c.text) for c in run.clips] == [
        (r["start_frame"], r["end_frame"], r["caption"]) for r in stored]
    assert [c.confidence for c in run.clips] == pytest.approx([r["confidence"] for r in stored])
    assert [c.end_frame for c in run.clips] == [29, 44, 49]  # two full clips and the tail
    assert run.frames == 50 and run.clip_len == 30 and "wam" in run.vocabulary


def test_runs_are_named_by_file_or_by_path_when_files_share_a_name(media):
    runs = caption_checkpoints([media["video"]], [media["a"], media["b"]], tail=False)
    assert [r.name for r in runs] == [f"seq2seq-concat ({media['a']})", f"seq2seq-concat ({media['b']})"]
    assert [c.text for c in runs[0].clips] == [c.text for c in runs[1].clips]
    with pytest.raises(UsageError, match="--beam 0"):
        caption_checkpoints([media["video"]], [media["a"]], beam_size=0)
    with pytest.raises(CheckpointError, match="checkpoint not found"):
        caption_checkpoints([media["video"]], [media["a"], media["root"] / "none.pt"])


def test_checkpoint_paths(media):
    assert checkpoint_paths() == [default_checkpoint()]
    assert checkpoint_paths([media["a"]]) == [media["a"]]
    with pytest.raises(CheckpointError, match="no <variant>/best.pt"):
        checkpoint_paths([], media["root"])


def test_contact_sheet_has_a_row_per_video_and_a_tile_per_pick(media):
    png = contact_sheet([(media["video"], [(0, ["first"]), (49, ["last", "a second line"])]),
                         (media["video"], [(10, ["one"])])], width=100)
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    tile_h = 75 + 2 + 2 + 12 * 2  # 64 x 48 frames at width 100, two text lines, a 1-pixel border
    assert image.shape == (2 * tile_h, 2 * 102, 3)
