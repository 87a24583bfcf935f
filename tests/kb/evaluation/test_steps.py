"""Real clips judged by their smoothed steps (rsk.kb.evaluation.steps), on hand-made clips and labels."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from rsk.kb.evaluation.judge import read_labels, score_runs
from rsk.kb.evaluation.steps import STEPS_SUFFIX, score_next_steps, smoothed_run


@dataclass(frozen=True)
class Clip:  # what rsk.captioner.videos.VideoClip has that the smoothing reads
    video: str
    start_frame: int
    end_frame: int
    start_seconds: float
    end_seconds: float
    text: str
    confidence: float
    probs: tuple = ()


@dataclass
class Run:
    name: str
    checkpoint: str
    clips: list = field(default_factory=list)
    vocabulary: tuple = ("robot", "move")


def clips_of(video: str, texts: list[str], confidence: float = 0.6) -> list[Clip]:
    """A clip every 0.5 s, 30 frames long, as `rsk caption` samples a 30 fps video."""
    return [Clip(video, 15 * i, 15 * i + 29, i / 2, (15 * i + 29) / 30, t, confidence) for i, t in enumerate(texts)]


# the arm reaches, carries the bottle (one clip flickers to a release of a cup), lets go and withdraws
CARRY = (["robot empty_move"] * 3 + ["robot move plastic_bottle"] * 3 + ["robot release glass_cup"]
         + ["robot move plastic_bottle"] * 2 + ["robot release plastic_bottle"] * 2 + ["robot empty_move"] * 2)


def carry_labels(folder: Path) -> Path:
    """A labels file for CARRY's video `a.mp4` (in `folder`): what the arm really did, segment by segment."""
    (folder / "a.mp4").write_bytes(b"not read here")
    labels = folder / "labels.jsonl"
    labels.write_text(json.dumps({"clip": "a.mp4", "segments": [
        {"from_s": 0.0, "to_s": 2.0, "command": "franka empty_move"},
        {"from_s": 2.0, "to_s": 2.9, "command": "franka grasp plastic_bottle"},
        {"from_s": 2.9, "to_s": 5.0, "command": "franka move plastic_bottle"},
        {"from_s": 5.0, "to_s": 6.0, "command": "franka release plastic_bottle"},
        {"from_s": 6.0, "to_s": 8.0, "command": "franka empty_move"}]}) + "\n")
    return labels


def test_each_clip_is_judged_by_its_step_and_keeps_its_frames():
    a = clips_of("a.mp4", CARRY)
    b = clips_of("b.mp4", ["human grasp glass_cup"] * 3, confidence=0.5)
    out = smoothed_run(Run("m", "m.pt", a + b))
    assert out.name == "m" + STEPS_SUFFIX and out.checkpoint == "m.pt" and out.vocabulary == ("robot", "move")
    assert [(c.video, c.start_frame, c.end_frame, c.end_seconds) for c in out.clips] == \
        [(c.video, c.start_frame, c.end_frame, c.end_seconds) for c in a + b]
    assert [c.clip_text for c in out.clips] == [c.text for c in a + b]
    said = [c.text for c in out.clips[: len(a)]]
    # the flicker is the carry it interrupts; the first move is the grasp the grammar needs before it
    assert said[6] == "robot move plastic_bottle"
    assert said[3] == "robot grasp plastic_bottle"
    assert said[:3] == ["robot empty_move"] * 3 and said[-4:-2] == ["robot release plastic_bottle"] * 2
    # the other video is smoothed on its own: its grasp is not the arm's carry
    assert [c.text for c in out.clips[len(a):]] == ["human grasp glass_cup"] * 3
    # a step's confidence: the mean over its clips of the confidence of those that said it (0 for others)
    carry = [c for c in out.clips if c.text == "robot move plastic_bottle"]
    assert len(carry) == 5 and all(c.confidence == pytest.approx(0.6 * 4 / 5) for c in carry)
    assert out.clips[0].confidence == pytest.approx(0.6)


def test_clips_given_out_of_order_are_smoothed_in_time_order():
    a = clips_of("a.mp4", CARRY)
    forward = smoothed_run(Run("m", "m.pt", a))
    backward = smoothed_run(Run("m", "m.pt", a[::-1]))
    assert [(c.end_frame, c.text) for c in backward.clips] == [(c.end_frame, c.text) for c in forward.clips]


def test_the_steps_row_beside_the_clips_row(tmp_path):
    labels = carry_labels(tmp_path)
    run = Run("m", "m.pt", clips_of(str(tmp_path / "a.mp4"), CARRY))
    report = score_runs(read_labels(labels), [run, smoothed_run(run)], baseline="robot move centric_mug")
    clips, steps, constant = report.rows
    assert [r.name for r in report.models] == ["m", "m" + STEPS_SUFFIX] and constant.constant
    assert clips.clips == steps.clips == constant.clips == 13  # the same clips: one constant row
    # the grasp clip and the flicker are right as steps and wrong as clips; nothing else changes
    assert steps.action == pytest.approx(clips.action + 2 / 13)
    assert steps.sentence == pytest.approx(clips.sentence + 2 / 13)


def test_each_steps_expectation_is_judged_against_the_next_labelled_segment(tmp_path):
    labels = carry_labels(tmp_path)
    steps = smoothed_run(Run("m", "m.pt", clips_of(str(tmp_path / "a.mp4"), CARRY)))
    assert [(s.sentence, s.expected) for s in steps.steps] == [
        ("robot empty_move", "robot grasp something"),            # the reach: a grasp, object unknown
        ("robot grasp plastic_bottle", "robot hold plastic_bottle"),  # the training script holds after a grasp
        ("robot move plastic_bottle", "robot pour something from plastic_bottle"),  # and pours after a move
        # training always pours before it releases: after a release with no pour, a five-way tie (0.1 each),
        # broken alike in every run (the first of the action words in order)
        ("robot release plastic_bottle", "robot empty_move"),
        ("robot empty_move", "robot grasp something")]
    assert [round(s.probability, 2) for s in steps.steps] == [0.45, 0.77, 0.8, 0.1, 0.45]
    n = score_next_steps(read_labels(labels), steps)
    # the last step overlaps the last segment most: not scored; the reach's grasp (robot right as a kind)
    # and the withdrawal after the release are right
    assert (n.scored, n.right, n.action_right) == (4, 2, 2)
