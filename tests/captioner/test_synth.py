"""`rsk synth`: layout, determinism, coverage, splits and the truth of the ground-truth boxes."""
from __future__ import annotations

import hashlib
import itertools
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from rsk.captioner.datasets import clip_samples, load_rsrgbd
from rsk.captioner.synth import Renderer, plan_video, video_seed, write_dataset
from rsk.captioner.synth.tasks import MAX_SEED, MAX_VIDEOS, SPLIT_OFFSET
from rsk.cli.main import app
from rsk.errors import UsageError

from ..conftest import REFERENCE

# The 26 object tokens of the RS-RGBD vocabulary (../shared/reference/README.md), written out here
# so that the test does not trust the generator's own list.
VOCABULARY = """beverage blender_cup centric_bowl centric_mug cereal_box cereal_flake cold_milk cold_oil
cold_water glass_cup glass_mug glass_water_kettle hard_bottle hard_water_kettle hot_milk hot_water
iron_pan iron_pot milk_can oil_bottle paper_cup pasta pasta_box plastic_bottle rice rice_bag""".split()


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_vocabulary_matches_reference():
    readme = REFERENCE / "README.md"
    if not readme.exists():
        pytest.skip("../shared/reference not present")
    text = readme.read_text()
    block = text[text.index("- Objects:"):text.index("- Manipulators:")]
    words = re.findall(r"[a-z_]+", block.replace("Objects", ""))
    assert sorted(words) == sorted(VOCABULARY)


def test_layout_and_annotations_round_trip(tmp_path: Path):
    report = write_dataset(tmp_path, videos=2, split="train", width=64, height=48)
    assert len(report.videos) == 2
    videos = load_rsrgbd(tmp_path)
    assert [v.task for v in videos] == ["human_grasp_pour", "wam_grasp_pour"]
    for v in videos:
        plan = plan_video("train", int(v.name[-5:]), 0, 64, 48)
        assert v.n_frames == plan.n_frames == len(v.frames)
        assert v.frames[0] == v.path / v.name / "0_rgb.png"
        assert cv2.imread(str(v.frames[-1])).shape == (48, 64, 3)
        assert v.segments == [(a, b, ph.command) for a, b, ph in plan.segments()]
        assert [s.text for s in v.actions] == [ph.action for _, _, ph in plan.segments()]
        assert len(v.kb) == len(v.segments) and all(s.items[0] for s in v.kb)
        boxes = v.load_boxes()
        assert len(boxes) == v.n_frames
        assert all(b["command"] == v.command_at(i) for i, b in enumerate(boxes))
        assert v.split == "train" and v.fps == 30.0
        clips = clip_samples(v, L=30)
        assert clips and all(c.command == v.command_at(c.end) for c in clips)


def test_same_seed_same_bytes(tmp_path: Path):
    a, b = tmp_path / "a", tmp_path / "b"
    write_dataset(a, videos=1, split="train", width=64, height=48)
    write_dataset(b, videos=1, split="train", width=64, height=48)
    assert _digest(a) == _digest(b)
    first = [next(iter(Renderer(plan_video("train", 0, s, 64, 48)).frames()))[0] for s in (0, 0, 1)]
    assert first[0].tobytes() == first[1].tobytes() != first[2].tobytes()


def test_mp4_layout(tmp_path: Path):
    write_dataset(tmp_path, videos=1, split="stream", width=96, height=72, fmt="mp4")
    (v,) = load_rsrgbd(tmp_path, split_filter="stream")
    assert v.frames is None and v.video == v.path / f"{v.name}.mp4"
    cap = cv2.VideoCapture(str(v.video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == v.n_frames
    ok, frame = cap.read()
    cap.release()
    assert ok and frame.shape == (72, 96, 3)


def test_training_and_evaluation_never_share_a_seed():
    ranges = sorted((off, off + MAX_SEED * MAX_VIDEOS) for off in SPLIT_OFFSET.values())
    assert all(hi <= lo2 for (_, hi), (lo2, _) in zip(ranges, ranges[1:]))
    train = {video_seed("train", s, i) for s in range(3) for i in range(50)}
    for split in ("stream", "unknown", "complex"):
        assert not train & {video_seed(split, s, i) for s in range(3) for i in range(50)}
    with pytest.raises(UsageError):
        video_seed("train", MAX_SEED, 0)


def test_default_training_set_covers_vocabulary_and_both_manipulators():
    """The default `rsk synth OUT` (40 training videos) names every object and uses both manipulators."""
    plans = [plan_video("train", i, 0, 96, 72) for i in range(40)]
    said = {w for p in plans for _, _, ph in p.segments() for w in ph.command.split()}
    drawn = {o.token for p in plans for o in p.objects} | {o.substance for p in plans for o in p.objects}
    assert set(VOCABULARY) <= said
    assert set(VOCABULARY) - {"cereal_flake", "rice", "pasta", "cold_water", "hot_water", "cold_milk", "hot_milk",
                              "cold_oil", "beverage"} <= drawn
    assert {"human", "wam"} <= said
    assert {"human", "wam"} <= {a for p in plans for a in p.actors}
    actions = {ph.action for p in plans for _, _, ph in p.segments()}
    assert actions == {"empty_move", "grasp", "hold", "move", "pour", "release", "point"}


def test_training_sources_are_not_tied_to_a_task():
    """Every source container is poured from by both manipulators, with and without pointing, in the
    training videos `make model` renders (seeds 0-26): were the source fixed by the task, a model would
    learn who pours from what instead of looking (the evaluation splits draw the source at random)."""
    seen: dict[str, set[str]] = {}
    for seed in range(27):
        for i in range(40):
            plan = plan_video("train", i, seed, 96, 72)
            seen.setdefault(plan.objects[0].token, set()).add(plan.task)
    assert len(seen) == 16  # every container but iron_pan (only ever a destination)
    for src, tasks in seen.items():
        assert tasks == {"human_grasp_pour", "wam_grasp_pour", "human_point_and_intend",
                         "wam_point_and_intend"}, src
    # and each seed's videos 0-15 and 16-31 still use every container
    for seed in (0, 5):
        for start in (0, 16):
            plans = [plan_video("train", i, seed, 96, 72) for i in range(start, start + 16)]
            assert {p.objects[0].token for p in plans} | {p.objects[1].token for p in plans} >= set(seen)


@pytest.mark.parametrize("split", ["train", "stream", "unknown", "complex"])
def test_boxes_lie_on_drawn_objects(split: str):
    plan = plan_video(split, 1, 0, 160, 120)
    r = Renderer(plan)
    seen_manips = set()
    for i, (img, truth) in enumerate(r.frames()):
        if i % 23:
            continue
        bare = r.background(i).astype(np.int16)
        for item in truth["objects"] + truth["manipulators"] + truth["substances"]:
            x0, y0, x1, y1 = (int(round(v)) for v in item["box"])
            diff = np.abs(img[y0:y1 + 1, x0:x1 + 1].astype(np.int16) - bare[y0:y1 + 1, x0:x1 + 1]).max(2)
            changed = float((diff > 12).mean())
            assert changed > 0.15, f"frame {i}: {item.get('id', item['token'])} box {item['box']} is empty table"
            if "effector" in item:
                seen_manips.add(item["token"])
        tb = truth["target_box"]
        if truth["command"] and truth["action"] != "pour":
            if tb is None:  # only a manipulator entering or leaving the view has no box
                assert truth["target"] is None and truth["action"] == "empty_move"
            else:
                assert tb in [o["box"] for o in truth["objects"] + truth["manipulators"]]
    assert seen_manips == set(plan.actors)


def test_nothing_is_drawn_outside_the_boxes():
    """The converse: a changed pixel far from every box would mean an object without a box."""
    plan = plan_video("train", 3, 0, 160, 120)
    r = Renderer(plan)
    for i, (img, truth) in enumerate(r.frames()):
        if i % 61:
            continue
        changed = np.abs(img.astype(np.int16) - r.background(i).astype(np.int16)).max(2) > 12
        free = np.ones_like(changed)
        for item in truth["objects"] + truth["manipulators"] + truth["substances"]:
            x0, y0, x1, y1 = item["box"]
            # shadows and steam fall just outside an object's box
            free[max(int(y0) - 14, 0):int(y1) + 6, max(int(x0) - 10, 0):int(x1) + 11] = False
        assert (changed & free).mean() < 0.002, f"frame {i}: drawn pixels outside every box"


def test_complex_target_is_the_pointed_one_and_colour_is_ambiguous():
    for i in range(6):
        plan = plan_video("complex", i, 0, 160, 120)
        cmds = [ph for _, _, ph in plan.segments()]
        point = next(ph for ph in cmds if ph.action == "point")
        grasp = next(ph for ph in cmds if ph.action == "grasp")
        assert point.target == grasp.target and point.command.startswith("human point")
        assert grasp.command.startswith("wam grasp")
        target = next(o for o in plan.objects if o.label == grasp.target)
        same = [o for o in plan.objects if o is not target and o.substance == target.substance]
        assert len(plan.objects) >= 4 and same, "another object holds the same substance"


def test_unknown_split_draws_unseen_appearance():
    from rsk.captioner.synth.scene import TEXTURES

    train = [plan_video("train", i, 0, 96, 72).scene for i in range(8)]
    unknown = [plan_video("unknown", i, 0, 96, 72).scene for i in range(8)]
    assert {s.domain for s in unknown} == {"unknown"} and {s.domain for s in train} == {"train"}
    assert not {s.texture for s in unknown} & set(TEXTURES["train"])


def test_stream_split_is_slower_with_pauses():
    def hold_segments(split):
        return [sum(1 for _, _, ph in plan_video(split, i, 0, 96, 72).segments() if ph.action == "hold")
                for i in range(6)]

    def frames(split, tasks):
        return np.mean([plan_video(split, i, 0, 96, 72).n_frames for i in range(8)
                        if plan_video(split, i, 0, 96, 72).task in tasks])

    assert max(hold_segments("stream")) >= 2 > max(hold_segments("train"))
    assert frames("stream", {"eval_human_grasp_pour_stream"}) > frames("train", {"human_grasp_pour"})


def test_cli_synth(tmp_path: Path):
    runner = CliRunner()
    out = tmp_path / "d"
    res = runner.invoke(app, ["synth", "-o", str(out), "--videos", "1", "--size", "64x48"])
    assert res.exit_code == 0, res.output
    assert "1 videos" in res.output
    res = runner.invoke(app, ["synth", "-o", str(out), "--videos", "1", "--size", "64x48"])
    assert res.exit_code == 2 and "exists; pass --overwrite" in res.output
    res = runner.invoke(app, ["synth", "-o", str(out), "--size", "big"])
    assert res.exit_code == 2 and "--size 'big'" in res.output
    res = runner.invoke(app, ["synth", "-o", str(out), "--size", "97x73", "--emit", "mp4"])
    assert res.exit_code == 2 and "mp4 needs an even width and height (e.g. 96x72)" in res.output
    res = runner.invoke(app, ["synth", "-o", str(out), "--split", "nope"])
    assert res.exit_code == 2 and "unknown split" in res.output


@pytest.mark.slow
def test_workers_give_the_same_bytes(tmp_path: Path):
    write_dataset(tmp_path / "one", videos=3, split="all", width=64, height=48, workers=1)
    write_dataset(tmp_path / "two", videos=3, split="all", width=64, height=48, workers=2)
    assert _digest(tmp_path / "one") == _digest(tmp_path / "two")


def test_frames_do_not_depend_on_what_was_rendered_before():
    def digest(split: str, index: int) -> str:
        h = hashlib.sha256()
        for img, _ in itertools.islice(Renderer(plan_video(split, index, 0, 64, 48)).frames(), 0, 330, 5):
            h.update(img.tobytes())
        return h.hexdigest()

    alone = digest("complex", 2)
    for split, index in (("train", 5), ("unknown", 1)):
        digest(split, index)
    assert digest("complex", 2) == alone
