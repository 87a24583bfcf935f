"""Judging captions against labels through the ontology, on hand-made labels and predictions."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from rsk.errors import DatasetError, UsageError
from rsk.kb.evaluation.judge import ROBOT, HUMAN, Taxonomy, judge, read_fields, read_labels, score_runs
from rsk.kb.evaluation.page import FAILURE_BEGIN, FAILURE_END, kept_block, real_video_page, score_table
from rsk.kb.ontology.terms import RS


@pytest.fixture(scope="module")
def taxonomy() -> Taxonomy:
    return Taxonomy.default()


def write_labels(folder: Path, *records: dict, clips: bool = True) -> Path:
    for r in records:
        if clips and "clip" in r:
            (folder / r["clip"]).parent.mkdir(parents=True, exist_ok=True)
            (folder / r["clip"]).write_bytes(b"not read here")
    path = folder / "labels.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


SEGMENTS = [{"from_s": 0.0, "to_s": 1.0, "command": "franka empty_move"},
            {"from_s": 1.0, "to_s": 2.0, "command": "franka grasp plastic_bottle"},
            {"from_s": 2.5, "to_s": 3.0, "command": "franka pour cold_water from plastic_bottle to centric_mug"}]


def test_read_labels_and_the_segment_of_a_last_frame(tmp_path):
    path = write_labels(tmp_path, {"clip": "clips/a.mp4", "segments": SEGMENTS, "manipulator": "Franka"},
                        {"clip": "b.gif", "segments": [{"from_s": 0, "to_s": 4, "command": "Human  empty_move"}]})
    a, b = read_labels(path)
    assert a.path == (tmp_path / "clips" / "a.mp4").resolve() and a.clip == "clips/a.mp4" and a.line == 1
    assert a.manipulator == "Franka" and b.segments[0].command == "human empty_move"
    assert a.segment_at(0.0).command == "franka empty_move"
    assert a.segment_at(1.0).command == "franka grasp plastic_bottle"  # from_s <= t < to_s
    assert a.segment_at(2.2) is None  # between segments: dropped
    assert a.segment_at(3.0).command.startswith("franka pour")  # the last segment holds its end
    assert a.segment_at(3.01) is None  # past the last segment: dropped


@pytest.mark.parametrize("record, message", [
    ({"segments": SEGMENTS}, "no 'clip'"),
    ({"clip": "a.mp4", "segments": []}, "'segments' must be a non-empty list"),
    ({"clip": "a.mp4", "segments": [{"from_s": 0, "command": "human empty_move"}]}, "segment 1 needs numbers"),
    ({"clip": "a.mp4", "segments": [{"from_s": 2, "to_s": 1, "command": "human empty_move"}]}, "segment 1 ends at 1.0 s"),
    ({"clip": "a.mp4", "segments": [SEGMENTS[1], SEGMENTS[0]]}, "segment 2 starts at 0.0 s, before segment 1 ends"),
    ({"clip": "a.mp4", "segments": [{"from_s": 0, "to_s": 1, "command": "human grab glass_cup"}]},
     "segment 1: word 2 'grab': expected an action"),
])
def test_bad_labels_name_the_line_and_the_fault(tmp_path, record, message):
    path = write_labels(tmp_path, {"clip": "ok.mp4", "segments": SEGMENTS}, record)
    with pytest.raises(DatasetError) as err:
        read_labels(path)
    assert message in str(err.value) and "labels.jsonl:2: " in str(err.value)


def test_labels_file_errors(tmp_path):
    with pytest.raises(DatasetError, match="no such labels file"):
        read_labels(tmp_path / "none.jsonl")
    path = write_labels(tmp_path, {"clip": "missing.mp4", "segments": SEGMENTS}, clips=False)
    with pytest.raises(DatasetError, match=r"labels.jsonl:1: clip missing.mp4 not found .*relative to the labels file"):
        read_labels(path)
    path.write_text('{"clip": "x.mp4",\n')
    with pytest.raises(DatasetError, match=r"labels.jsonl:1: not JSON"):
        read_labels(path)
    path.write_text("\n\n")
    with pytest.raises(DatasetError, match="no labelled clips"):
        read_labels(path)
    path = write_labels(tmp_path, {"clip": "v.mp4", "segments": SEGMENTS}, {"clip": "./v.mp4", "segments": SEGMENTS})
    with pytest.raises(DatasetError, match="labels.jsonl:2: clip ./v.mp4 is labelled twice .*line 1"):
        read_labels(path)


def test_kinds_arms_and_coarse_groups_come_from_the_taxonomy(taxonomy):
    assert taxonomy.kind("human") == HUMAN
    assert taxonomy.kind("wam") == ROBOT and taxonomy.kind("robot_arm") == ROBOT
    assert taxonomy.kind("franka") == ROBOT and taxonomy.kind("xarm7") == ROBOT  # the ontology's arms
    assert taxonomy.kind("lab_arm_mk2") == ROBOT  # a manipulator word the ontology lacks is a robot
    assert taxonomy.kind("glass_cup") is None and taxonomy.kind(None) is None
    assert taxonomy.names_arm("wam") and taxonomy.names_arm("franka") and taxonomy.names_arm("lab_arm_mk2")
    assert not taxonomy.names_arm("robot_arm") and not taxonomy.names_arm("human")
    assert taxonomy.coarse("glass_mug") == taxonomy.coarse("paper_cup") == "cup or mug"
    assert taxonomy.coarse("plastic_bottle") == taxonomy.coarse("oil_bottle") == "bottle"
    assert taxonomy.coarse("hard_water_kettle") == "kettle" and taxonomy.coarse("iron_pot") == "pot or lid"
    assert taxonomy.coarse("centric_bowl") == "bowl"
    assert taxonomy.coarse("iron_pan") is None and taxonomy.coarse("teacup_of_doom") is None
    assert taxonomy.classes("glass_cup") >= {RS.GlassCup, RS.Cup, RS.Container}
    assert RS.Mug not in taxonomy.classes("glass_cup")
    assert taxonomy.classes("franka") >= {RS.FrankaArm, RS.RobotArm}
    assert taxonomy.classes("lab_arm_mk2") == frozenset({"lab_arm_mk2"}) and taxonomy.classes(None) == frozenset()


def test_a_generic_robot_is_right_as_a_kind_and_in_the_sentence_but_not_as_an_arm(taxonomy):
    j = judge("ur_arm move centric_mug", "robot move centric_mug", taxonomy)
    assert j.kind and j.arm is False and j.action and j.object_exact and j.object_coarse and j.sentence
    j = judge("robot_arm move centric_mug", "robot move centric_mug", taxonomy)
    assert j.arm is None and j.sentence  # robot_arm names no specific arm: no arm score
    j = judge("wam grasp glass_cup", "wam grasp glass_cup", taxonomy)
    assert j.arm is True and j.sentence and j.object_sets[0] == j.object_sets[1]


def test_the_issue_example_is_wrong_in_every_field_but_the_kind(taxonomy):
    # a Franka lifting a bottle, called a human pouring from a kettle
    j = judge("franka move plastic_bottle", "human pour hot_water from hard_water_kettle to glass_mug", taxonomy, 0.93)
    assert j.kind_label == ROBOT and j.kind_predicted == HUMAN and not j.kind
    assert j.arm is False and not j.action and not j.sentence
    assert j.object_label == "plastic_bottle" and j.object_predicted == "hard_water_kettle"  # a pour's source
    assert j.object_exact is False and j.object_coarse is False
    # the right kind with the wrong arm word still counts as the kind
    j = judge("franka move plastic_bottle", "wam move hard_bottle", taxonomy)
    assert j.kind and j.arm is False and not j.object_exact and j.object_coarse and not j.sentence


def test_empty_moves_have_no_object_and_move_is_not_empty_move(taxonomy):
    j = judge("franka empty_move", "robot move centric_mug", taxonomy)
    assert not j.action and j.object_exact is None and j.object_sets is None and not j.sentence
    j = judge("human move glass_cup", "human empty_move", taxonomy)
    assert not j.action and j.object_exact is False and j.object_sets[1] == frozenset()


def test_a_sentence_the_grammar_rejects_is_read_word_by_word(taxonomy):
    fields = read_fields("wam grasp")
    assert not fields.parsed and fields.manipulator == "wam" and fields.action == RS.Grasping and fields.object is None
    fields = read_fields("human pour cold_water from glass_cup to")
    assert not fields.parsed and fields.action == RS.Pouring and fields.object == "glass_cup"
    j = judge("wam grasp glass_cup", "wam grasp", taxonomy)
    assert j.kind and j.action and j.object_exact is False and not j.sentence and not j.parsed
    j = judge("wam grasp glass_cup", "", taxonomy)
    assert j.kind_predicted is None and not j.kind and not j.action


@dataclass
class Clip:
    video: str
    start_frame: int
    end_frame: int
    end_seconds: float
    text: str
    confidence: float


@dataclass
class Run:
    name: str
    checkpoint: str
    clips: list = field(default_factory=list)


def test_score_runs_with_a_baseline_row(tmp_path, taxonomy):
    path = write_labels(tmp_path, {"clip": "a.mp4", "segments": SEGMENTS},
                        {"clip": "h.mp4", "segments": [{"from_s": 0, "to_s": 1, "command": "human grasp glass_mug"}]})
    videos = read_labels(path)
    a, h = str(tmp_path / "a.mp4"), str(tmp_path / "h.mp4")
    run = Run("m", "m.pt", [
        Clip(a, 0, 9, 0.9, "wam move centric_mug", 0.9),  # label franka empty_move: kind only
        Clip(a, 5, 14, 1.4, "wam grasp plastic_bottle", 0.8),  # all right (arm wrong: wam is no franka)
        Clip(a, 10, 19, 2.2, "wam grasp plastic_bottle", 0.7),  # between segments: dropped
        Clip(a, 15, 24, 2.9, "human pour cold_water from glass_cup to centric_mug", 0.6),  # action right
        Clip(h, 0, 9, 0.9, "human grasp glass_cup", 0.5),  # all but the exact object (coarse right)
    ])
    report = score_runs(videos, [run], taxonomy, baseline="robot move centric_mug", labels=str(path))
    model, constant = report.rows
    assert [r.name for r in report.models] == ["m"] and constant.constant
    assert model.clips == constant.clips == 4 and model.dropped == constant.dropped == 1
    # kind: robot recall 2 of 3, human 1 of 1 -> 5/6; action 3 of 4; sentence 1 of 4
    assert model.kind == pytest.approx(5 / 6) and model.action == 0.75 and model.sentence == 0.25
    assert model.arm == 0.0 and model.arm_clips == 3
    # object clips: plastic_bottle (right), plastic_bottle said glass_cup, glass_mug said glass_cup
    assert model.object_clips == 3 and model.object_exact == pytest.approx(1 / 3)
    assert model.object_coarse == pytest.approx(2 / 3)
    # confidences 0.9, 0.8, 0.6, 0.5 against right F, T, F, F: AUROC 2 of 3 pairs
    assert model.auroc == pytest.approx(2 / 3)
    assert model.ece == pytest.approx((0.9 + 0.2 + 0.6 + 0.5) / 4)
    # the constant caption: robot always (kind 0.5), move never labelled, mug never the object
    assert constant.kind == 0.5 and constant.action == 0.0 and constant.object_coarse == pytest.approx(1 / 3)
    assert math.isnan(constant.ece) and math.isnan(constant.auroc)
    table = score_table(report)
    assert "| m | 4 | 0.83 | 1.00 / 0.67 |" in table and "| constant `robot move centric_mug` | 4 | 0.50 |" in table
    with pytest.raises(UsageError, match="captioned but not in the labels file"):
        score_runs(videos, [Run("x", "x.pt", [Clip(str(tmp_path / "other.mp4"), 0, 9, 0.3, "wam grasp glass_cup", 1.0)])], taxonomy)
    with pytest.raises(UsageError, match="--baseline 'robot'"):
        score_runs(videos, [run], taxonomy, baseline="robot")
    text = {k: v for k, v in model.summary().items()}
    assert text["human_clips"] == 1 and text["robot_clips"] == 3 and text["ece_bins"] == 10


def test_the_page_keeps_its_hand_written_failure_modes(tmp_path, taxonomy):
    path = write_labels(tmp_path, {"clip": "a.mp4", "segments": SEGMENTS})
    videos = read_labels(path)
    run = Run("m", "m.pt", [Clip(str(tmp_path / "a.mp4"), 5, 14, 1.4, "wam grasp plastic_bottle", 0.8)])
    report = score_runs(videos, [run], taxonomy, labels="labels.jsonl")
    first = real_video_page(report, "rsk evaluate --real labels.jsonl")
    assert FAILURE_BEGIN in first and "go here" in kept_block(first)
    edited = first.replace(kept_block(first), "The arm hides the bottle.\n\nSecond paragraph.")
    again = real_video_page(report, "rsk evaluate --real labels.jsonl", previous=edited)
    assert "The arm hides the bottle.\n\nSecond paragraph.\n" + FAILURE_END in again
    assert "![" not in again and ".png" not in again.split("## Contact sheet")[0]
    assert "| a.mp4 | 5–14 | 1.40 | franka grasp plastic_bottle | wam grasp plastic_bottle | 0.80 |" in again


def test_a_none_label_needs_the_same_sentence_and_has_no_kind(taxonomy, tmp_path):
    j = judge("none", "none", taxonomy)
    assert j.sentence and j.kind_label is None and j.action and j.object_exact is None
    assert not judge("none", "wam grasp glass_cup", taxonomy).sentence
    path = write_labels(tmp_path, {"clip": "a.mp4", "segments": [{"from_s": 0, "to_s": 1, "command": "none"},
                                                                {"from_s": 1, "to_s": 2, "command": "human empty_move"}]})
    clips = [Clip(str(tmp_path / "a.mp4"), 0, 9, 0.5, "none", 0.9), Clip(str(tmp_path / "a.mp4"), 5, 14, 1.5, "human empty_move", 0.9)]
    [row] = score_runs(read_labels(path), [Run("m", "m.pt", clips)], taxonomy, baseline=None).rows
    assert row.kind == 1.0 and row.sentence == 1.0  # the `none` clip is left out of the kind


@pytest.mark.parametrize("clip, message", [
    ("../outside.mp4", "lies outside the labels file's folder"),
    ("{abs}", "lies outside the labels file's folder"),
    ("clips/../../outside.mp4", "lies outside the labels file's folder"),
    ("/dev/zero", "lies outside the labels file's folder"),
    ("a\u0000b.mp4", "no 'clip'"),
    ("clips", "is not a regular file"),
])
def test_a_labels_file_names_only_videos_in_its_own_folder(tmp_path, clip, message):
    """Issue 18 audit: a labels file from someone else could point `rsk evaluate --real` (and its contact
    sheet of frames) at any video on the machine, or at a device it would read for ever."""
    (tmp_path / "outside.mp4").write_bytes(b"x")
    labels = tmp_path / "set" / "labels.jsonl"
    (tmp_path / "set" / "clips").mkdir(parents=True)
    labels.write_text(json.dumps({"clip": clip.replace("{abs}", str(tmp_path / "outside.mp4")), "segments": SEGMENTS}) + "\n")
    with pytest.raises(DatasetError) as err:
        read_labels(labels)
    assert message in str(err.value) and "labels.jsonl:1: " in str(err.value)


def test_a_deeply_nested_label_line_is_one_error(tmp_path):
    path = tmp_path / "labels.jsonl"
    path.write_text("[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(DatasetError, match="labels.jsonl:1: JSON nested too deeply"):
        read_labels(path)
    with pytest.raises(DatasetError, match="not a regular file"):
        read_labels(tmp_path)


def test_settings_are_checked_before_any_captioning():
    from rsk.kb.evaluation.judge import check_settings

    for bins, words in ((0, "--bins 0: must be at least 1"), (10 ** 9, "--bins 1000000000: must be at most 1,000")):
        with pytest.raises(UsageError, match=words):
            check_settings(None, bins)
    check_settings(None, 1000)
