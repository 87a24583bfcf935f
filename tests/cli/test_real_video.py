"""`rsk caption` on what its model finds unfamiliar: perception measures, the ontology names, the
calibrated confidences decide, every word is recorded with its class and confidence."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from rdflib import Dataset, Literal, URIRef
from typer.testing import CliRunner

from rsk.captioner.familiarity import validation_statistics
from rsk.cli.main import app
from tests.captioner._media import sentence_checkpoint, write_video

RS = "https://w3id.org/rsk/onto#"
runner = CliRunner()


def with_measurements(src: Path, dst: Path, p99: float, bias: float, spread: float = 1.0) -> Path:
    """A copy of a checkpoint that knows its training clips: familiar below energy `p99` (median
    `spread` below it), and a calibration whose confidence in its own sentence is sigmoid(bias)."""
    ckpt = torch.load(src, weights_only=True)
    weight = np.zeros((4, 1280), np.float32)
    weight[:, :4] = np.eye(4)  # energy: the mean square of the first four channels
    ckpt["info"]["familiarity"] = validation_statistics([0.0, 0.0, 0.0], weight, np.zeros(4))
    ckpt["info"]["familiarity"].update(p50=p99 - spread, p99=p99)
    ckpt["info"]["calibration"] = {"a": 0.0, "c": 0.0, "b": bias, "clips": 1, "right": 1}
    torch.save(ckpt, dst)
    return dst


@pytest.fixture(scope="module")
def media(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("real")
    plain = sentence_checkpoint(root / "grasp.pt", "wam grasp glass_cup")
    return {
        "plain": plain,
        # every clip unfamiliar (no energy is below -1), the model's own sentence trusted at 1e-9
        "unfamiliar": with_measurements(plain, root / "unfamiliar.pt", p99=-1.0, bias=-20.0),
        # every clip unfamiliar, but its own sentence still trusted at 0.99999
        "trusted": with_measurements(plain, root / "trusted.pt", p99=-1.0, bias=12.0),
        # every clip familiar
        "familiar": with_measurements(plain, root / "familiar.pt", p99=1e9, bias=3.0),
        "video": write_video(root / "v.mp4", n=75),
        "rendered": rendered(root / "synth"),
    }


def rendered(root: Path) -> Path:
    """One `rsk synth` render of the `unknown` split (objects in colours never trained on): rendered
    kitchen objects the ImageNet head takes for a bottle, a spatula, ..."""
    result = runner.invoke(app, ["synth", "-o", str(root), "--videos", "1", "--split", "unknown", "--format", "mp4"])
    assert result.exit_code == 0, result.output
    [video] = sorted(root.rglob("*.mp4"))
    return video


def jsonl(*args) -> list[dict]:
    result = runner.invoke(app, ["caption", *map(str, args), "--emit", "jsonl", "--no-progress"])
    assert result.exit_code == 0, result.output
    return [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]


def test_an_unfamiliar_clip_is_named_from_perception_through_the_ontology(media):
    clips = jsonl(media["rendered"], "--checkpoint", media["unfamiliar"])
    assert all(c["familiarity"] is not None and c["familiarity"] < 0.3 for c in clips)
    named = [c for c in clips if c["named_by"] == "perception"]
    assert named, [c["caption"] for c in clips]
    for c in named:
        assert 0 < c["confidence"] < 1 and c["caption"].split()[0] in ("robot", "human")
        agent = c["caption"].split()[0]
        assert c["entities"][agent]["class"] == RS + ("RobotArm" if agent == "robot" else "HumanHand")
        assert [w["word"] for w in c["words"]] == c["caption"].split()
        assert all(w["class"].startswith(RS) for w in c["words"] if w["word"] not in ("from", "to", "with"))
    objects = {c["caption"].split()[2] for c in named if len(c["caption"].split()) > 2}
    assert objects, "perception named no object"  # a rendered object, named by the ImageNet head's synsets


def test_the_summary_counts_the_clips_perception_named(media, tmp_path):
    """`rsk caption` says how many clips it found unlike its training frames and named by perception, so a
    user pointing it at new footage knows whose words they read; a familiar run says nothing of it."""
    out = tmp_path / "strange.jsonl"
    result = runner.invoke(app, ["caption", str(media["rendered"]), "--checkpoint", str(media["unfamiliar"]),
                                 "--emit", "jsonl", "-o", str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    named = sum(json.loads(line)["named_by"] == "perception" for line in out.read_text().splitlines())
    assert named > 0
    assert f", {named} clips unlike the model's training frames named by perception (docs/real-video.md)" in result.output
    familiar = runner.invoke(app, ["caption", str(media["rendered"]), "--checkpoint", str(media["familiar"]),
                                   "--emit", "jsonl", "-o", str(tmp_path / "familiar.jsonl"), "--no-progress"])
    assert familiar.exit_code == 0 and "named by perception" not in familiar.output


def test_where_perception_sees_nothing_to_act_on_the_model_keeps_its_words(media):
    """A frame of coloured shapes holds nothing the ImageNet head knows: perception measured only the
    manipulator's kind, and a sentence built on that alone would be a guess (`robot empty_move`)."""
    clips = jsonl(media["video"], "--checkpoint", media["unfamiliar"])
    assert all(c["familiarity"] < 0.3 for c in clips)
    assert {c["named_by"] for c in clips} == {"model"} and {c["caption"] for c in clips} == {"wam grasp glass_cup"}


def test_an_unfamiliar_clip_says_nothing_of_what_its_agent_reaches_for(media):
    """The anticipation (`<agent> grasp ...?`) is the model's words; where it finds the clip unfamiliar they
    are worth nothing, so it is not asked: the same video and words, with and without it."""
    familiar = jsonl(media["video"], "--checkpoint", media["familiar"])
    assert all([(a["action"], a["word"]) for a in c["anticipation"]] == [("grasp", "glass_cup")] for c in familiar)
    strange = jsonl(media["video"], "--checkpoint", media["unfamiliar"], "--no-perception")
    assert all(c["familiarity"] < 0.3 and c["anticipation"] == [] for c in strange)
    assert [c["caption"] for c in strange] == [c["caption"] for c in familiar]


def test_the_model_keeps_its_words_where_its_calibration_trusts_them_more(media):
    assert {c["caption"] for c in jsonl(media["video"], "--checkpoint", media["trusted"])} == {"wam grasp glass_cup"}
    familiar = jsonl(media["video"], "--checkpoint", media["familiar"])
    assert {c["caption"] for c in familiar} == {"wam grasp glass_cup"}
    assert all(c["confidence"] == pytest.approx(1 / (1 + np.exp(-3.0))) for c in familiar)  # calibrated
    assert {c["named_by"] for c in familiar} == {"model"}
    assert {c["caption"] for c in jsonl(media["video"], "--checkpoint", media["unfamiliar"], "--no-perception")} \
        == {"wam grasp glass_cup"}
    # a checkpoint that cannot tell familiar from unfamiliar keeps its words, as before
    assert {c["caption"] for c in jsonl(media["video"], "--checkpoint", media["plain"])} == {"wam grasp glass_cup"}


def test_a_clip_only_a_little_past_the_validation_clips_keeps_the_model_words(media, tmp_path):
    """Familiarity between the gate (captioner.pipeline.UNFAMILIAR, 0.3) and the 99th percentile (0.5):
    rendered footage lives there (a development render's clips reach 0.38), so perception does not
    measure it, even where the calibration distrusts the model's sentence; real footage scores 0.01."""
    width = 50.0  # familiarity = 1 / (1 + exp((energy - p99) / width)): wide, so every clip lands near one value
    probe = with_measurements(media["plain"], tmp_path / "probe.pt", p99=0.0, bias=0.0, spread=2 * width)
    energies = [width * np.log(1 / c["familiarity"] - 1) for c in jsonl(media["video"], "--checkpoint", probe)]
    p99 = float(np.mean(energies) - width * np.log(1 / 0.4 - 1))  # familiarity 0.4
    near = with_measurements(media["plain"], tmp_path / "near.pt", p99=p99, bias=-20.0, spread=2 * width)
    clips = jsonl(media["video"], "--checkpoint", near)
    assert all(0.3 < c["familiarity"] < 0.5 for c in clips), [c["familiarity"] for c in clips]
    assert {c["named_by"] for c in clips} == {"model"} and {c["caption"] for c in clips} == {"wam grasp glass_cup"}


def test_every_word_is_recorded_with_the_class_it_stands_for(media, tmp_path):
    out = tmp_path / "run.trig"
    result = runner.invoke(app, ["caption", str(media["video"]), "--checkpoint", str(media["familiar"]),
                                 "-o", str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    ds = Dataset()
    ds.parse(out, format="trig")
    rows = list(ds.query("""
        PREFIX rs: <https://w3id.org/rsk/onto#>
        SELECT ?word ?class ?confidence WHERE { GRAPH ?g {
            ?clip rs:hasWordSense ?s . ?s rs:senseWord ?word ; rs:denotes ?class ; rs:confidence ?confidence } }"""))
    words = {(str(r.word), str(r["class"])) for r in rows}
    assert words == {("wam", RS + "WAMArm"), ("grasp", RS + "Grasping"), ("glass_cup", RS + "GlassCup")}
    assert all(0 <= float(r.confidence) <= 1 for r in rows)


def test_min_confidence_leaves_clips_out_and_counts_them(media):
    result = runner.invoke(app, ["caption", str(media["video"]), "--checkpoint", str(media["familiar"]),
                                 "--emit", "jsonl", "--no-progress", "--min-confidence", "0.99"])
    assert result.exit_code == 0
    assert not [line for line in result.stdout.splitlines() if line.startswith("{")]
    assert "4 clips below confidence 0.99 left out" in result.stderr
    bad = runner.invoke(app, ["caption", str(media["video"]), "--min-confidence", "1.5"])
    assert bad.exit_code == 2 and "--min-confidence 1.5" in bad.stderr


LOADED = """
import sys
from rsk.cli.launch import main
sys.argv = ["rsk", *sys.argv[1:]]
try:
    main()
finally:
    heavy = ("torch", "networkx", "tqdm", "ai_edge_litert", "rsk.captioner.perception")
    print("LOADED", " ".join(sorted(m for m in sys.modules if m.split(".")[0] in heavy[:4] or m.startswith(heavy[4]))),
          file=sys.stderr)
"""


def loaded_by_caption(video: Path, checkpoint: Path, cache: Path) -> set[str]:
    import os
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", LOADED, "caption", str(video), "--checkpoint", str(checkpoint),
                          "--emit", "jsonl", "--no-progress"], capture_output=True, text=True,
                         env=dict(os.environ, RSK_CACHE_DIR=str(cache)), timeout=600)
    assert run.returncode == 0, run.stderr
    [line] = [line for line in run.stderr.splitlines() if line.startswith("LOADED")]
    return set(line.split()[1:])


def test_perception_is_imported_only_when_a_clip_looks_unfamiliar(media, tmp_path, monkeypatch):
    """What `rsk caption` imports, as a new process: a familiar run no perception (nor torch, networkx
    for G_e's triples, tqdm without a progress bar); an unfamiliar one the scene watcher."""
    from rsk.captioner.backbone import load_backbone
    from rsk.captioner.runtime import load_captioner

    monkeypatch.setenv("RSK_CACHE_DIR", str(tmp_path / "cache"))
    for name in ("familiar", "unfamiliar"):  # exported here once, so the runs below need no torch
        load_backbone(load_captioner(media[name]).inference().backbone)
    assert loaded_by_caption(media["video"], media["familiar"], tmp_path / "cache") == set()
    unfamiliar = loaded_by_caption(media["video"], media["unfamiliar"], tmp_path / "cache")
    assert "rsk.captioner.perception.scene" in unfamiliar and not unfamiliar & {"torch", "networkx"}
