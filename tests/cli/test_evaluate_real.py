"""`rsk evaluate --real`: real-clip scoring end to end, on clips the tests make and on ../shared/realvideo."""
from __future__ import annotations

from collections import Counter

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rsk.cli.main import app
from tests.captioner._media import sentence_checkpoint, write_video
from tests.conftest import SHARED

REALVIDEO = SHARED / "realvideo"
runner = CliRunner()


def run(*argv):
    return runner.invoke(app, ["evaluate", *map(str, argv)])


@pytest.fixture(scope="module")
def labelled(tmp_path_factory) -> dict[str, Path]:
    """Two small videos, a hand-written labels file and two tiny checkpoints that always say one thing."""
    root = tmp_path_factory.mktemp("real")
    (root / "clips").mkdir()
    write_video(root / "clips" / "robot.mp4", n=80)
    write_video(root / "clips" / "hand.mp4", n=40)
    labels = root / "labels.jsonl"
    labels.write_text(
        json.dumps({"clip": "clips/robot.mp4", "manipulator": "a Franka", "segments": [
            {"from_s": 0.0, "to_s": 1.2, "command": "franka empty_move"},
            {"from_s": 1.2, "to_s": 2.5, "command": "franka grasp glass_cup"}]}) + "\n"
        + json.dumps({"clip": "clips/hand.mp4", "segments": [
            {"from_s": 0.0, "to_s": 2.0, "command": "human grasp glass_cup"}]}) + "\n")
    return {
        "labels": labels,
        "grasp": sentence_checkpoint(root / "grasp.pt", "wam grasp glass_cup"),
        "pour": sentence_checkpoint(root / "pour.pt", "human pour cold_water from glass_cup to centric_bowl"),
    }


def rows(predictions: Path) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for line in predictions.read_text().splitlines():
        record = json.loads(line)
        out.setdefault(record["model"], []).append(record)
    return out


def test_two_checkpoints_and_the_constant_caption_side_by_side(labelled, tmp_path):
    page, preds, sheet = tmp_path / "docs" / "real-video.md", tmp_path / "p.jsonl", tmp_path / "build" / "sheet.png"
    result = run("--real", labelled["labels"], "--checkpoint", labelled["grasp"], "--checkpoint", labelled["pour"],
                 "--no-meteor", "-q", "--markdown", page, "--predictions", preds, "--contact-sheet", sheet)
    assert result.exit_code == 0, result.output
    # clips end at frames 29, 44, 59, 74 and (tail) 79 of robot.mp4, the last past its labels;
    # 29 and (tail) 39 of hand.mp4
    grasp, pour = "seq2seq-concat (grasp.pt)", "seq2seq-concat (pour.pt)"  # tiny models without attention
    table = result.output
    #       model | clips | kind | human / robot | arm | action | object exact | hP/hR/hF | coarse | sentence
    assert f"| {grasp} | 6 | 0.50 | 0.00 / 1.00 | 0.00 | 0.83 | 1.00 | 1.00 / 1.00 / 1.00 | 1.00 | 0.50 |" in table
    assert f"| {pour} | 6 | 0.50 | 1.00 / 0.00 | 0.00 | 0.00 | 1.00 |" in table
    assert "| constant `robot move centric_mug` | 6 | 0.50 | 0.00 / 1.00 | 0.00 | 0.00 | 0.00 |" in table
    constant_row = next(line for line in table.splitlines() if line.startswith("| constant"))
    assert constant_row.endswith("| – | – |")  # no confidence: no ECE, no AUROC
    by_model = rows(preds)
    assert {r["prediction"] for r in by_model[grasp]} == {"wam grasp glass_cup"}
    assert [(r["video"], r["end_frame"]) for r in by_model[grasp]] == [
        ("clips/robot.mp4", 29), ("clips/robot.mp4", 44), ("clips/robot.mp4", 59), ("clips/robot.mp4", 74),
        ("clips/hand.mp4", 29), ("clips/hand.mp4", 39)]
    text = page.read_text()
    assert "**6 clips** (2 of a human, 4 of a robot;\n1 dropped)" in text and "## Failure modes" in text
    assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "This run wrote it to" in text and "![" not in text

    # regenerating keeps the hand-written failure modes; --no-tail drops the tail clips
    from rsk.kb.evaluation.page import kept_block

    page.write_text(text.replace(kept_block(text), "Hand-written: the gripper hides the cup."))
    again = run("--real", labelled["labels"], "--checkpoint", labelled["grasp"], "--no-meteor", "-q",
                "--no-tail", "--markdown", page, "--baseline", "")
    assert again.exit_code == 0, again.output
    assert f"| {grasp} | 5 |" in again.output and "constant" not in again.output  # no tail clips
    assert "Hand-written: the gripper hides the cup." in page.read_text()


def test_the_labels_rate_times_the_clips_where_the_file_disagrees(labelled, tmp_path):
    """A labels file's `fps` is the rate its segments were timed at: a video whose file says 30 fps but
    that was filmed at 10 is read as `rsk caption --fps 10` reads it (10-frame clips, 0.5 s apart); a
    rate within rounding of the file's (29.97 against 30) changes nothing; a rate that is no rate is
    refused on its line."""
    root = labelled["labels"].parent
    (tmp_path / "robot.mp4").write_bytes((root / "clips" / "robot.mp4").read_bytes())  # 80 frames, "30 fps"

    def end_frames(fps: float | None) -> list[tuple[int, float]]:
        record = {"clip": "robot.mp4", "segments": [{"from_s": 0.0, "to_s": 9.0, "command": "franka grasp glass_cup"}]}
        labels, preds = tmp_path / f"labels-{fps}.jsonl", tmp_path / f"p-{fps}.jsonl"
        labels.write_text(json.dumps({**record, **({} if fps is None else {"fps": fps})}) + "\n")
        result = run("--real", labels, "--checkpoint", labelled["grasp"], "--no-meteor", "-q", "--baseline", "",
                     "--predictions", preds)
        assert result.exit_code == 0, result.output
        return [(r["end_frame"], r["end_seconds"]) for r in rows(preds)["seq2seq-concat (grasp.pt)"]]

    own = end_frames(None)
    assert own[:2] == [(29, 0.967), (44, 1.467)], own  # 30 fps: 30-frame clips every 15 frames
    assert end_frames(29.97) == own
    slow = end_frames(10.0)
    assert slow[:3] == [(9, 0.9), (14, 1.4), (19, 1.9)], slow  # 10 fps: the training clip's second, 10 frames
    for bad in ("0", "-5", "1e9", "\"30\"", "true"):
        labels = tmp_path / "bad-rate.jsonl"
        labels.write_text('{"clip": "robot.mp4", "fps": %s, "segments": [{"from_s": 0, "to_s": 1, '
                          '"command": "human empty_move"}]}\n' % bad)
        result = run("--real", labels, "--checkpoint", labelled["grasp"], "-q")
        assert result.exit_code == 3 and "bad-rate.jsonl:1: 'fps' is" in result.output, (bad, result.output)
        assert result.output.count("\n") == 1


def test_bad_usage_and_bad_labels(labelled, tmp_path):
    result = run("--real", labelled["labels"], tmp_path)
    assert result.exit_code == 2 and "leave out DATA" in result.output
    result = run()
    assert result.exit_code == 2 and "give a dataset folder DATA, or --real LABELS.jsonl" in result.output
    result = run("--real", tmp_path / "none.jsonl")
    assert result.exit_code == 3 and "no such labels file" in result.output and result.output.count("\n") == 1
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"clip": "gone.mp4", "segments": [{"from_s": 0, "to_s": 1, "command": "human empty_move"}]}\n')
    result = run("--real", bad)
    assert result.exit_code == 3 and "bad.jsonl:1: clip gone.mp4 not found" in result.output
    page = tmp_path / "page.md"
    page.write_text("earlier page")
    result = run("--real", labelled["labels"], "--checkpoint", tmp_path / "missing.pt", "--markdown", page)
    assert result.exit_code == 3 and "checkpoint not found" in result.output
    assert page.read_text() == "earlier page"  # nothing written over
    result = run("--real", labelled["labels"], "--checkpoint", labelled["grasp"], "--baseline", "robot", "-q")
    assert result.exit_code == 2 and "--baseline 'robot'" in result.output
    # issue 18 audit: a page that is not text was read only after every video had been captioned
    page.write_bytes(b"\xff\xfe\x00 not text")
    result = run("--real", labelled["labels"], "--checkpoint", labelled["grasp"], "--markdown", page, "-q")
    assert result.exit_code == 2 and "cannot read the page it would replace" in result.output
    assert result.output.count("\n") == 1 and page.read_bytes() == b"\xff\xfe\x00 not text"
    result = run("--real", labelled["labels"], "--bins", "1000000000", "-q")
    assert result.exit_code == 2 and "--bins 1000000000: must be at most 1,000" in result.output


@pytest.mark.slow
def test_the_real_clips(tmp_path):
    """The eleven real clips with the shipped checkpoint. The clips of the eight videos at 24-37.5 fps are
    the issue's (155 of its 177); the three slower cameras (6, 10 and 15 fps) get clips of the training
    clip's second (Captioner.window_for): 74 instead of 22. The constant caption's figures on the issue's
    177 clips were 0.50 / 0.29 / 0.28 / 0.10."""
    labels = REALVIDEO / "labels.jsonl"
    if not labels.is_file():
        pytest.skip(f"{labels} not present (../shared/realvideo is only beside rsk's own checkout)")
    page, preds = tmp_path / "real-video.md", tmp_path / "p.jsonl"
    result = run("--real", labels, "--no-meteor", "-q", "--markdown", page, "--predictions", preds, "--steps")
    assert result.exit_code == 0, result.output
    constant = next(line for line in result.output.splitlines() if line.startswith("| constant"))
    cells = [c.strip() for c in constant.strip("|").split("|")]
    # clips, kind, human / robot, arm, action, exact, hP/hR/hF, coarse, sentence
    assert cells[1] == "229" and cells[2] == "0.50" and cells[5] == "0.31" and cells[8] == "0.20" and cells[9] == "0.07"
    # the shipped model, with perception: still too sure in absolute terms, but perception's sentences count
    # how sure it is that the object named is the one acted on (ECE 0.37 before, AUROC 0.89)
    model = next(line for line in result.output.splitlines() if line.startswith("| seq2seq-concat-att"))
    cells = [c.strip() for c in model.strip("|").split("|")]
    assert cells[1] == "229" and float(cells[12]) <= 0.25 and float(cells[13]) >= 0.85, model
    # its clips judged by their smoothed steps: a move before any grasp is the grasp, a flicker the step
    # around it, and a step's confidence counts the clips that disagree with it (0.36 / 0.31 / 0.14
    # against 0.34 / 0.27 / 0.18 on 2026-12-17; ECE 0.12 against 0.15 once a generic object word counted)
    steps = next(line for line in result.output.splitlines() if "smoothed steps" in line)
    smooth = [c.strip() for c in steps.strip("|").split("|")]
    assert float(smooth[5]) > float(cells[5]) and float(smooth[8]) > float(cells[8]), (model, steps)
    assert float(smooth[12]) < float(cells[12]), (model, steps)
    nxt = next(line for line in page.read_text().splitlines()
               if line.startswith(f"| {smooth[0]} | ") and line.count("|") == 5)  # the next-step table
    scored, right = (int(c.split()[0]) for c in nxt.strip("|").split("|")[1:3])
    assert scored >= 40 and 0 < right < scored / 2, nxt  # 7 of 45 on 2026-12-17: the synthetic script's table
    records = rows(preds)
    assert len(records) == 3 and all(len(v) == 229 for v in records.values())
    per_video = Counter(r["video"] for r in next(iter(records.values())))
    slow = {"clips/fp3_franka_pour_bottle_cup.mp4": 28, "clips/ssi_arm_lid_on_pot.mp4": 39, "clips/human_rgb.gif": 7}
    assert {v: per_video[v] for v in slow} == slow
    assert sum(n for v, n in per_video.items() if v not in slow) == 155
    text = page.read_text()
    assert "![" not in text and "realvideo/clips" not in text


def test_steps_rows_judge_each_clip_by_its_smoothed_step(labelled, tmp_path):
    preds, page = tmp_path / "p.jsonl", tmp_path / "page.md"
    result = run("--real", labelled["labels"], "--checkpoint", labelled["pour"], "--steps", "--no-meteor", "-q",
                 "--predictions", preds, "--markdown", page)
    assert result.exit_code == 0, result.output
    pour = "seq2seq-concat (pour.pt)"
    names = [line.split("|")[1].strip() for line in result.output.splitlines()[2:] if line.startswith("|")]
    assert names == [pour, f"{pour}, smoothed steps", "constant `robot move centric_mug`"]
    by_model = rows(preds)
    clips, steps = by_model[pour], by_model[f"{pour}, smoothed steps"]
    assert [(r["video"], r["end_frame"]) for r in steps] == [(r["video"], r["end_frame"]) for r in clips]
    # every clip says the same pour, so the video is one step saying it (tests/kb/evaluation/test_steps.py
    # has clips that the steps correct)
    assert {r["prediction"] for r in clips} == {r["prediction"] for r in steps} == {
        "human pour cold_water from glass_cup to centric_bowl"}
    text = page.read_text()
    assert f"### {pour}, smoothed steps" in text
    # one step per video, each overlapping its last segment or none after it: nothing to score next
    assert f"| {pour}, smoothed steps | 0 | 0 | 0 |" in text
    result = run(tmp_path, "--steps")
    assert result.exit_code == 2 and "--steps judges real clips" in result.output
