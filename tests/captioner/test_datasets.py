"""Loaders: RS-RGBD records read exactly, clip sampling as the authors did, IIT-V2C in its real format,
and one-line errors naming the file and line for every malformed record."""
from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from rsk.captioner.datasets import (clip_ends, clip_samples, load_iit_v2c, load_rsrgbd, read_records,
                                    task_split)
from rsk.errors import DatasetError, UsageError

FIXTURES = Path(__file__).parent / "fixtures"


def _video(root: Path, task: str, name: str, n: int, command: str, depth: bool = False) -> Path:
    """A hand-made RS-RGBD video: n tiny frames, optional depth files, a command.txt."""
    folder = root / task / name
    frames = folder / name
    frames.mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(frames / f"{i}_rgb.png"), np.full((4, 6, 3), i, np.uint8))
        if depth:
            np.save(frames / f"{i}_depth.npy", np.zeros((4, 6), np.uint16))
    (folder / "semantics").mkdir()
    (folder / "semantics" / "command.txt").write_text(command)
    return folder


def test_rsrgbd_exact_format(tmp_path: Path):
    cmd = "0, 39\nhuman grasp glass_cup\n\n40, 89\nhuman pour cold_water from glass_cup to centric_bowl\n\n"
    _video(tmp_path, "human_grasp_pour", "v1", 100, cmd, depth=True)
    _video(tmp_path, "eval_wam_grasp_pour_complex", "v2", 40, "5, 30\nwam grasp plastic_bottle\n")
    _video(tmp_path, "eval_human_grasp_pour", "v3", 30, "0, 29\nhuman release glass_cup\n\n")
    folder = tmp_path / "human_grasp_pour" / "v1"
    (folder / "semantics" / "action.txt").write_text("0, 39\ngrasp, human, glass_cup\n\n40, 89\npour\n\n")
    videos = load_rsrgbd(tmp_path)
    assert [v.name for v in videos] == ["v3", "v2", "v1"]
    v1 = videos[2]
    assert v1.n_frames == 100 and v1.fps == 30.0 and v1.split == "train"
    assert v1.frames[7].name == "7_rgb.png"  # depth files ignored, numeric order
    assert v1.segments == [(0, 39, "human grasp glass_cup"),
                           (40, 89, "human pour cold_water from glass_cup to centric_bowl")]
    assert v1.actions[0].items == ("grasp", "human", "glass_cup") and v1.actions[1].line == 4
    assert v1.boxes_path is None and v1.load_boxes() == []
    assert [v.split for v in videos] == ["eval", "complex", "train"]
    assert [v.name for v in load_rsrgbd(tmp_path, "train")] == ["v1"]
    assert [v.name for v in load_rsrgbd(tmp_path, "eval")] == ["v3", "v2"]
    assert [v.name for v in load_rsrgbd(tmp_path, "complex")] == ["v2"]
    assert [v.name for v in load_rsrgbd(tmp_path, lambda s: s != "train")] == ["v3", "v2"]
    with pytest.raises(UsageError):
        load_rsrgbd(tmp_path, "val")


def test_clip_sampling_as_the_authors():
    assert clip_ends(100, 30) == [29, 44, 59, 74, 89]
    assert clip_ends(100, 30, tail=True) == [29, 44, 59, 74, 89, 99]
    assert clip_ends(20, 30, tail=True) == []
    assert clip_ends(7, 4) == [3, 5]


def test_clip_samples_label_by_last_frame_and_drop_outside(tmp_path: Path):
    cmd = "0, 39\nhuman grasp glass_cup\n\n60, 99\nhuman release glass_cup\n\n"
    _video(tmp_path, "human_grasp_pour", "v", 100, cmd)
    (v,) = load_rsrgbd(tmp_path)
    got = [(c.start, c.end, c.command) for c in clip_samples(v, L=30)]
    # ends 29 (grasp), 44 and 59 outside every segment (dropped), 74 and 89 (release)
    assert got == [(0, 29, "human grasp glass_cup"), (45, 74, "human release glass_cup"),
                   (60, 89, "human release glass_cup")]
    assert [c.end for c in clip_samples(v, L=30, tail=True)] == [29, 74, 89, 99]


@pytest.mark.parametrize("text, line, words", [
    ("0, 10\ngrasp\n\n12 14\nrelease\n\n", 4, "expected '<start_frame>, <end_frame>'"),
    ("0, 10\n\n", 2, "missing the text line"),
    ("0, 10\ngrasp\nrelease\n", 3, "expected a blank line"),
    ("9, 3\ngrasp\n\n", 1, "after end frame"),
    ("0, 10\ngrasp\n\n10, 12\nhold\n\n", 4, "overlap the record at line 1"),
    ("0, 50\ngrasp\n\n", 1, "beyond the video's 20 frames"),
    ("0, 5\n, x\n\n", 2, "empty label"),
])
def test_malformed_semantics_name_file_and_line(tmp_path: Path, text: str, line: int, words: str):
    path = tmp_path / "command.txt"
    path.write_text(text)
    with pytest.raises(DatasetError) as err:
        read_records(path, n_frames=20)
    assert str(err.value).startswith(f"{path}:{line}: ") and words in str(err.value)


def test_missing_frame_and_missing_files(tmp_path: Path):
    folder = _video(tmp_path, "human_grasp_pour", "v", 5, "0, 4\nhuman grasp glass_cup\n\n")
    (folder / "v" / "2_rgb.png").unlink()
    with pytest.raises(DatasetError, match=r"frame 2_rgb.png missing"):
        load_rsrgbd(tmp_path)
    shutil.rmtree(folder / "v")
    with pytest.raises(DatasetError, match=r"neither a frames folder v/ nor v.mp4"):
        load_rsrgbd(tmp_path)
    with pytest.raises(DatasetError, match="not a folder"):
        load_rsrgbd(tmp_path / "nowhere")


def test_malformed_boxes_name_file_and_line(tmp_path: Path):
    folder = _video(tmp_path, "human_grasp_pour", "v", 3, "0, 2\nhuman grasp glass_cup\n\n")
    good = '{"frame": %d, "objects": [], "manipulators": [], "target_box": null}\n'
    (folder / "boxes.jsonl").write_text(good % 0 + good % 1 + '{"frame": 2, "objects": [{"box": [1, 2]}], '
                                        '"manipulators": []}\n')
    (v,) = load_rsrgbd(tmp_path)
    with pytest.raises(DatasetError, match=r"boxes.jsonl:3: a objects entry lacks a box"):
        v.load_boxes()
    (folder / "boxes.jsonl").write_text(good % 0 + good % 1)
    with pytest.raises(DatasetError, match=r"2 lines for 3 frames"):
        v.load_boxes()
    (folder / "boxes.jsonl").write_text(good % 0 + "{oops\n")
    with pytest.raises(DatasetError, match=r"boxes.jsonl:2: not valid JSON"):
        v.load_boxes()


def test_task_split_names():
    assert task_split("human_grasp_pour") == "train"
    assert task_split("eval_wam_grasp_pour_complex") == "complex"
    assert task_split("eval_human_grasp_pour_stream") == "stream"
    assert task_split("eval_human_grasp_pour") == "eval"


def test_iit_v2c_fixture_in_its_real_format():
    root = FIXTURES / "iit_v2c"
    train = load_iit_v2c(root, "train")
    assert [r.clip_id for r in train] == ["P28_cam02_P28_sandwich_12", "P03_cam01_P03_coffee_4",
                                           "S07_cam04_S07_salad_21"]
    first = train[0]
    assert (first.start, first.end, first.command, first.line) == (1201, 1243, "righthand scoop butter", 1)
    assert [p.name for p in first.frames] == [f"P28_cam02_P28_sandwich_12_{i}.png" for i in (1, 10, 19, 28)]
    assert first.fps == 15.0
    (test,) = load_iit_v2c(root, "test")
    assert test.command == "righthand put teabag cup" and len(test.frames) == 3
    with pytest.raises(UsageError):
        load_iit_v2c(root, "val")


@pytest.mark.parametrize("text, line, words", [
    ("P01_cam01_x_1\n10 20\nrighthand take cup\n\nP01 cam01\n1 2\nlefthand hold\n\n", 5, "without spaces"),
    ("P01_cam01_x_1\n10, 20\nrighthand take cup\n\n", 2, "expected '<start> <end>'"),
    ("P01_cam01_x_1\n10 20\n\n", 3, "missing the command"),
    ("P01_cam01_x_1\n10 20\nrighthand take cup\nextra\n", 4, "expected a blank line"),
    ("P01_cam01_x_1\n30 20\nrighthand take cup\n\n", 2, "after end frame"),
])
def test_iit_v2c_malformed_records(tmp_path: Path, text: str, line: int, words: str):
    (tmp_path / "frames" / "P01_cam01_x_1").mkdir(parents=True)
    (tmp_path / "train.txt").write_text(text)
    with pytest.raises(DatasetError) as err:
        load_iit_v2c(tmp_path, "train")
    assert str(err.value).startswith(f"{tmp_path / 'train.txt'}:{line}: ") and words in str(err.value)


def test_iit_v2c_missing_frames(tmp_path: Path):
    (tmp_path / "train.txt").write_text("P01_cam01_x_1\n10 20\nrighthand take cup\n\n")
    with pytest.raises(DatasetError, match=r"train.txt:1: no frames folder for clip P01_cam01_x_1"):
        load_iit_v2c(tmp_path, "train")


def test_example_video_and_its_ground_truth_agree():
    from rsk.captioner.datasets import load_video

    root = Path(__file__).resolve().parents[2] / "examples"
    v = load_video(root / "pour", task="human_grasp_pour")
    assert v.video == root / "pour.mp4"
    cap = cv2.VideoCapture(str(v.video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == v.n_frames == len(v.load_boxes())
    cap.release()
    assert any("pour" in text for _, _, text in v.segments)
