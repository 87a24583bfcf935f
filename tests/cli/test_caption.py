"""`rsk caption` end to end: video -> captions -> dynamic graph in every output, validation, bad inputs."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest
import torch
from rdflib import Dataset, Graph, Literal, URIRef
from rdflib.compare import isomorphic
from typer.testing import CliRunner

from rsk.cli.main import app
from tests.captioner._media import ROOT, sentence_checkpoint, write_gif, write_rgbd_folder, write_video

RS = "https://w3id.org/rsk/onto#"
PROV = "http://www.w3.org/ns/prov#"
BASE = "urn:rsk:run:test/"
runner = CliRunner()


@pytest.fixture(scope="module")
def media(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("caption")
    return {
        "ckpt": sentence_checkpoint(root / "grasp.pt", "wam grasp glass_cup"),
        "video": write_video(root / "v.mp4", n=75),
        "short": write_video(root / "short.mp4", n=20),
    }


def caption(*args: str):
    return runner.invoke(app, ["caption", *map(str, args)])


def without_run_times(g: Graph) -> Graph:
    """The run's start/end times differ between two runs; everything else must not."""
    out = Graph()
    for t in g:
        if t[1] not in (URIRef(PROV + "startedAtTime"), URIRef(PROV + "endedAtTime")):
            out.add(t)
    return out


def test_ttl_holds_every_clip_with_time_and_event(media, tmp_path):
    out = tmp_path / "run.ttl"
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--out", out, "--base", BASE)
    assert result.exit_code == 0, result.output
    assert "captioned 4 clips (75 frames)" in result.output
    g = Graph().parse(out, format="turtle")
    clips = sorted(
        (int(g.value(c, URIRef(RS + "startFrame"))), int(g.value(c, URIRef(RS + "endFrame"))))
        for c in g.subjects(URIRef(RS + "captionText"), Literal("wam grasp glass_cup"))
    )
    assert clips == [(0, 29), (15, 44), (30, 59), (45, 74)]
    clip1 = URIRef(BASE + "clip/1")
    assert float(g.value(clip1, URIRef(RS + "startSeconds"))) == pytest.approx(0.5)
    assert float(g.value(clip1, URIRef(RS + "endSeconds"))) == pytest.approx(44 / 30)
    assert 0.9 < float(g.value(clip1, URIRef(RS + "confidence"))) <= 1.0
    event = URIRef(BASE + "clip/1/event")
    assert (event, URIRef(RS + "observedIn"), clip1) in g
    assert (event, URIRef(RS + "hasAgent"), URIRef(BASE + "entity/wam")) in g
    assert (URIRef(BASE + "entity/wam"), URIRef(RS + "grasps"), URIRef(BASE + "entity/glass_cup")) in g


@pytest.mark.slow
def test_trig_nquads_and_ttl_hold_the_same_triples(media, tmp_path):
    outs = {}
    for suffix in ("trig", "nq", "ttl"):
        outs[suffix] = tmp_path / f"run.{suffix}"
        result = caption(media["video"], "--checkpoint", media["ckpt"], "--out", outs[suffix], "--base", BASE)
        assert result.exit_code == 0, result.output
    trig = Dataset().parse(outs["trig"], format="trig")
    nq = Dataset().parse(outs["nq"], format="nquads")
    assert {str(g.identifier) for g in trig.graphs() if len(g)} == {str(g.identifier) for g in nq.graphs() if len(g)}
    assert BASE + "clip/3" in {str(g.identifier) for g in trig.graphs()}
    for name in (BASE + "clip/2", BASE + "ontology"):
        assert isomorphic(trig.graph(URIRef(name)), nq.graph(URIRef(name)))
    flat = Graph()
    for s, p, o, _g in trig.quads((None, None, None, None)):
        flat.add((s, p, o))
    assert isomorphic(without_run_times(flat), without_run_times(Graph().parse(outs["ttl"], format="turtle")))


def test_jsonl_one_object_per_clip(media):
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--emit", "jsonl", "--base", BASE)
    assert result.exit_code == 0, result.output
    records = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [r["index"] for r in records] == [0, 1, 2, 3]
    r = records[1]
    assert (r["start_frame"], r["end_frame"], r["start"]) == (15, 44, pytest.approx(0.5))
    assert r["caption"] == "wam grasp glass_cup" and r["action"] == RS + "Grasping"
    assert r["roles"] == {"hasAgent": BASE + "entity/wam", "hasPatient": BASE + "entity/glass_cup"}
    assert r["entities"]["glass_cup"] == {"iri": BASE + "entity/glass_cup", "class": RS + "GlassCup"}
    assert len(r["token_probs"]) == 3 and r["parse_error"] is None
    # what comes next after a grasp of the cup, from the clips so far (docs/episodes.md)
    nxt = r["expected_next"]
    assert (nxt["agent"], nxt["object"]) == ("wam", "glass_cup") and nxt["action"] in ("hold", "move", "pour")
    assert 0 < nxt["probability"] <= 1


def test_no_expect_leaves_the_next_step_out(media, tmp_path):
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--emit", "jsonl", "--no-expect")
    assert result.exit_code == 0, result.output
    assert all(json.loads(line)["expected_next"] is None for line in result.stdout.splitlines() if line.startswith("{"))
    out = tmp_path / "run.trig"
    assert caption(media["video"], "--checkpoint", media["ckpt"], "-o", out).exit_code == 0
    assert "expectedNext" in out.read_text()
    assert caption(media["video"], "--checkpoint", media["ckpt"], "-o", out, "--no-expect").exit_code == 0
    assert "expectedNext" not in out.read_text()


def test_store_gets_each_clip(media, tmp_path):
    from rsk.kb.graph.store import open_store

    store = tmp_path / "store"
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--store", store, "--base", BASE)
    assert result.exit_code == 0, result.output
    s = open_store(store, read_only=True)
    try:
        rows = s.query(f"SELECT (COUNT(?c) AS ?n) WHERE {{ ?c a <{RS}Clip> }}").rows
        assert int(rows[0][0].value) == 4
    finally:
        s.close()


def test_store_and_jsonl_together(media, tmp_path):
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--store", tmp_path / "s", "--emit", "jsonl")
    assert result.exit_code == 0, result.output
    assert len([line for line in result.stdout.splitlines() if line.startswith("{")]) == 4


@pytest.mark.parametrize("kind", ["rgbd", "gif"])
def test_frame_folder_and_gif_sources(media, tmp_path, kind):
    source = write_rgbd_folder(tmp_path / "wam_pour", n=30) if kind == "rgbd" else write_gif(tmp_path / "a.gif", n=30)
    result = caption(source, "--checkpoint", media["ckpt"], "--emit", "jsonl")
    assert result.exit_code == 0, result.output
    (record,) = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert (record["start_frame"], record["end_frame"], record["caption"]) == (0, 29, "wam grasp glass_cup")


def test_fps_sets_an_image_folders_rate_and_the_clips_follow_it(media, tmp_path):
    """A frame folder carries no rate (30 assumed); at --fps 10 its clips last the model's second:
    10 frames, one every 5, on a clock of index / 10."""
    source = write_rgbd_folder(tmp_path / "wam_pour", n=30)
    result = caption(source, "--checkpoint", media["ckpt"], "--emit", "jsonl", "--fps", "10")
    assert result.exit_code == 0, result.output
    records = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [(r["start_frame"], r["end_frame"]) for r in records] == [(0, 9), (5, 14), (10, 19), (15, 24), (20, 29)]
    assert [r["start"] for r in records] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])


@pytest.mark.parametrize("value", ["0", "-5", "nan", "5000"])
def test_a_wrong_fps_is_a_one_line_usage_error(media, tmp_path, value):
    out = tmp_path / "out.nq"
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--fps", value, "--out", out)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("rsk: error:")]
    assert len(lines) == 1 and f"--fps {value}" in lines[0]
    assert ("finite number" if value == "nan" else "frames per second") in lines[0]
    assert not out.exists()


def test_validate_passes_a_consistent_stream(media):
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--validate", "--emit", "nquads")
    assert result.exit_code == 0, result.output
    assert "[Violation]" not in result.output


def test_validate_reports_a_pour_without_grasp(tmp_path, media):
    ckpt = sentence_checkpoint(tmp_path / "pour.pt", "wam pour cold_water from glass_cup to centric_bowl")
    out = tmp_path / "pour.ttl"
    result = caption(media["video"], "--checkpoint", ckpt, "--validate", "--out", out)
    assert result.exit_code == 1, result.output
    assert "[Violation] clip 0" in result.output
    assert out.exists()  # violations are a result: the graph is still written


def test_attention_video(media, tmp_path):
    video = tmp_path / "att.mp4"
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--attention-video", video, "--tail",
                     "--out", tmp_path / "g.ttl")
    assert result.exit_code == 0, result.output
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 75
    g = Graph().parse(tmp_path / "g.ttl")
    files = {str(o) for o in g.objects(None, URIRef(RS + "attentionFile"))}
    assert f"{video}#t=0.500,1.467" in files


def test_short_video_says_use_tail(media, tmp_path):
    out = tmp_path / "keep.ttl"
    out.write_text("# an earlier result\n")
    result = caption(media["short"], "--checkpoint", media["ckpt"], "--out", out)
    assert result.exit_code == 3
    assert "20 frames, shorter than one window of 30" in result.output and "--tail" in result.output
    assert out.read_text() == "# an earlier result\n"  # nothing already written is lost
    result = caption(media["short"], "--checkpoint", media["ckpt"], "--out", out, "--tail")
    assert result.exit_code == 0 and "captioned 1 clips" in result.output


def _bad(tmp_path: Path, kind: str) -> tuple[str, str]:
    if kind == "missing":
        return str(tmp_path / "nope.mp4"), "no such file"
    if kind == "undecodable":
        path = tmp_path / "noise.mp4"
        path.write_bytes(os.urandom(4096))
        return str(path), "cannot decode"
    if kind == "zero-length":
        path = tmp_path / "empty.mp4"
        path.write_bytes(b"")
        return str(path), "zero-length"
    if kind == "camera":
        return "97", "camera 97 did not open"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["missing", "undecodable", "zero-length", "camera"])
def test_bad_sources_are_one_line_exit_3(media, tmp_path, kind):
    source, message = _bad(tmp_path, kind)
    out = tmp_path / "out.nq"
    result = caption(source, "--checkpoint", media["ckpt"], "--out", out)
    assert result.exit_code == 3, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("rsk: error:")]
    assert len(lines) == 1 and message in lines[0]
    assert not out.exists() and not list(tmp_path.glob(".out.nq*"))


@pytest.mark.parametrize("content", ["random", "foreign-torch"])
def test_checkpoint_of_the_wrong_kind(media, tmp_path, content):
    bad = tmp_path / "model.pt"
    if content == "random":
        bad.write_bytes(os.urandom(2048))
    else:
        torch.save({"state_dict": {"w": torch.zeros(2)}}, bad)
    result = caption(media["video"], "--checkpoint", bad)
    assert result.exit_code == 3
    assert "rsk: error:" in result.output and str(bad) in result.output
    assert len([line for line in result.output.splitlines() if line.startswith("rsk: error:")]) == 1


def test_out_and_store_exclude_each_other(media, tmp_path):
    result = caption(media["video"], "--checkpoint", media["ckpt"], "--out", tmp_path / "a.ttl", "--store", tmp_path / "s")
    assert result.exit_code == 2 and "exclude each other" in result.output


@pytest.mark.slow
def test_ctrl_c_keeps_every_finished_clip(media, tmp_path):
    long_video = write_video(tmp_path / "long.mp4", n=300)
    out = tmp_path / "run.nq"
    env = dict(os.environ, RSK_CACHE_DIR=os.environ.get("RSK_CACHE_DIR", str(ROOT / ".rsk-cache")))
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("rsk")), "caption", str(long_video), "--checkpoint", str(media["ckpt"]),
         "--out", str(out), "--realtime", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        # Ctrl-C as at a terminal, even when the suite runs in the background (which ignores SIGINT,
        # and a child inheriting that never raises KeyboardInterrupt)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    partial = out.with_name(f".{out.name}.{proc.pid}.partial")  # the run's own: a next run never overwrites it
    deadline = time.time() + 60
    while time.time() < deadline and (not partial.exists() or "clip/1>" not in partial.read_text()):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    ds = Dataset().parse(out, format="nquads")
    clips = set(ds.subjects(URIRef(RS + "clipIndex"), None))
    assert 2 <= len(clips) < 19
    assert any(ds.triples((None, URIRef(PROV + "endedAtTime"), None)))


def test_a_feed_with_no_picture_is_counted_in_the_summary(tmp_path):
    """`rsk caption` with the shipped model on a black video and on snow: every clip has confidence 0 and
    the summary says how many showed no picture (and asks whether the lens is covered); with
    --min-confidence they are left out and still counted. A real scene has no such line."""
    import numpy as np

    rng = np.random.default_rng(0)
    for name, frame in (("black", lambda: np.zeros((120, 160, 3), np.uint8)),
                        ("snow", lambda: rng.integers(0, 256, (120, 160, 3), dtype=np.uint8))):
        video = tmp_path / f"{name}.mp4"
        writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (160, 120))
        for _ in range(45):
            writer.write(frame())
        writer.release()
        out = tmp_path / f"{name}.jsonl"
        result = caption(video, "--emit", "jsonl", "-o", out, "--no-progress")
        assert result.exit_code == 0, result.output
        lines = [json.loads(line) for line in out.read_text().splitlines()]
        assert len(lines) == 2 and all(r["confidence"] == 0.0 and r["familiarity"] == 0.0 and r["picture"] is False
                                       for r in lines)
        assert "2 clips with no picture (blank or noise: is the lens covered" in result.output
        kept = caption(video, "--emit", "jsonl", "-o", tmp_path / f"{name}-kept.jsonl", "--no-progress",
                       "--min-confidence", "0.1")
        assert kept.exit_code == 0, kept.output
        assert "2 clips below confidence 0.1 left out, 2 clips with no picture" in kept.output
    real = caption(ROOT / "examples" / "pour.mp4", "--emit", "jsonl", "-o", tmp_path / "pour.jsonl", "--no-progress")
    assert real.exit_code == 0 and "no picture" not in real.output
    assert all(json.loads(line)["picture"] is True for line in (tmp_path / "pour.jsonl").read_text().splitlines())


def covered_lens(tmp_path: Path) -> Path:
    """examples/pour.mp4's first 150 frames with frames 45-104 black: a lens covered for two seconds."""
    import numpy as np

    from rsk.captioner.stream import open_source

    frames = [f.image for _, f in zip(range(150), open_source(ROOT / "examples" / "pour.mp4"))]
    video = tmp_path / "covered.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (frames[0].shape[1], frames[0].shape[0]))
    for i, im in enumerate(frames):
        writer.write(np.zeros_like(im) if 45 <= i < 105 else cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
    writer.release()
    return video


def test_rsk_caption_says_when_the_picture_is_lost_and_when_it_comes_back(tmp_path):
    """examples/pour.mp4 with frames 45-104 black (a lens covered for two seconds): one warning at the
    first clip all black (clip 3, frames 45-74), one note when a clip shows the scene again (clip 6), and
    nothing for the clips before."""
    video = covered_lens(tmp_path)
    result = caption(video, "--emit", "jsonl", "-o", tmp_path / "covered.jsonl", "--no-progress")
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if "picture" in line and not line.startswith("captioned")]
    assert lines == ["rsk: warning: clip 3 (2.5 s): no picture (blank or noise): is the lens covered, the camera dead?",
                     "rsk: note: clip 6 (4.0 s): the picture is back"]
    pictures = [json.loads(line)["picture"] for line in (tmp_path / "covered.jsonl").read_text().splitlines()]
    assert pictures == [True, True, True, False, False, False, True, True, True]


def test_the_graph_says_how_far_each_clip_can_be_trusted(tmp_path):
    """The graph of `rsk caption` carries what the JSON lines say of trust, for SPARQL and SHACL: each
    clip's rs:familiarity and rs:namedBy, and rs:noPicture true on the clips of a covered lens (frames
    45-104 of examples/pour.mp4 black: clips 3-5), which a query finds by it; the run passes the
    clip shapes' checks of them, and a familiarity outside [0, 1] or a third namer does not."""
    from rsk.kb.rules.shacl import validate

    video = covered_lens(tmp_path)
    out = tmp_path / "covered.nq"
    result = caption(video, "--emit", "nquads", "-o", out, "--no-progress")
    assert result.exit_code == 0, result.output
    ds = Dataset().parse(out, format="nquads")
    blind = ds.query(f"""SELECT ?k ?f ?c WHERE {{ ?clip <{RS}noPicture> true ; <{RS}clipIndex> ?k ;
                         <{RS}familiarity> ?f ; <{RS}confidence> ?c }} ORDER BY ?k""")
    assert [(int(k), float(f), float(c)) for k, f, c in blind] == [(3, 0.0, 0.0), (4, 0.0, 0.0), (5, 0.0, 0.0)]
    clips = list(ds.subjects(URIRef(RS + "clipIndex"), None))
    familiar = {s: float(o) for s, o in ds.subject_objects(URIRef(RS + "familiarity"))}
    named = {s: str(o) for s, o in ds.subject_objects(URIRef(RS + "namedBy"))}
    assert len(clips) == 9 and set(familiar) == set(clips) == set(named)
    assert all(0.0 <= f <= 1.0 for f in familiar.values()) and max(familiar.values()) > 0.5
    assert set(named.values()) <= {"model", "perception"}
    def trust_problems(path) -> list[str]:
        return [r.message for r in validate(path).results
                if any(w in r.message for w in ("familiarity", "namedBy", "noPicture"))]

    assert trust_problems(out) == []
    clip = next(iter(named))
    lines = out.read_text().splitlines()
    for prop, bad in (("familiarity", '"1.5"^^<http://www.w3.org/2001/XMLSchema#double>'), ("namedBy", '"oracle"')):
        kept = [line for line in lines if not line.startswith(f"<{clip}> <{RS}{prop}> ")]
        broken = tmp_path / f"bad-{prop}.nq"
        broken.write_text("\n".join(kept + [f"<{clip}> <{RS}{prop}> {bad} ."]) + "\n")
        assert len(trust_problems(broken)) == 1, prop
