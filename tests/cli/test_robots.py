"""Robot-native input and output: bags captioned end to end, JSON lines, and `rsk serve`."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from datetime import datetime, timedelta, timezone
from pathlib import Path

import pytest
from rdflib import Dataset, Namespace, URIRef
from rosbags.rosbag2 import StoragePlugin
from typer.testing import CliRunner

from rsk.cli.main import app
from rsk.kb.graph.serve import SERVE_FILE, served_write_url, start
from tests.captioner._bags import FPS, T0, stamp_ns, write_ros1, write_ros2
from tests.captioner._media import ROOT, sentence_checkpoint, write_video

RS = Namespace("https://w3id.org/rsk/onto#")
TIME = Namespace("http://www.w3.org/2006/time#")
runner = CliRunner()
N_FRAMES = 75  # four clips of 30 at stride 15


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory) -> Path:
    return sentence_checkpoint(tmp_path_factory.mktemp("robots") / "grasp.pt", "wam grasp glass_cup")


def clip_stamps(path: Path) -> list[tuple[int, datetime]]:
    """(start frame, wall-clock start) of every clip of a saved TriG graph."""
    ds = Dataset()
    ds.parse(path, format="trig")
    g = ds.default_graph
    out = []
    for clip in g.subjects(RS.startFrame, None):
        begin = g.value(clip, TIME.hasBeginning)
        stamp = g.value(begin, TIME.inXSDDateTimeStamp)
        out.append((int(g.value(clip, RS.startFrame)), stamp.toPython()))
    return sorted(out)


@pytest.mark.parametrize("kind", ["ros1", "ros2-sqlite3", "ros2-mcap"])
def test_bag_is_captioned_with_message_stamps_as_clip_times(tmp_path, ckpt, kind):
    if kind == "ros1":
        bag = write_ros1(tmp_path / "rec.bag", {"/camera/color/image_raw": "bgr8"}, n=N_FRAMES)
    else:
        storage = StoragePlugin.SQLITE3 if kind.endswith("sqlite3") else StoragePlugin.MCAP
        bag = write_ros2(tmp_path / "rec2", storage=storage, n=N_FRAMES)
    out = tmp_path / "run.trig"
    result = runner.invoke(app, ["caption", str(bag), "--topic", "/camera/color/image_raw",
                                 "--checkpoint", str(ckpt), "--emit", "trig", "--out", str(out)])
    assert result.exit_code == 0, result.output
    stamps = clip_stamps(out)
    assert [frame for frame, _ in stamps] == [0, 15, 30, 45]
    epoch = datetime.fromtimestamp(T0, tz=timezone.utc)
    for frame, stamp in stamps:
        expected = epoch + timedelta(microseconds=frame * 10**6 // FPS)
        assert abs(stamp - expected) < timedelta(milliseconds=1), (frame, stamp, expected)


def test_a_stalled_bag_stores_every_clip_on_its_frames_stamps(tmp_path, ckpt):
    """The camera stops for 2 s after frame 39: each clip's rs:startSeconds/endSeconds are its first
    and last frame's header stamps (not frame / fps), and --at inside the stall answers from them."""
    bag = write_ros2(tmp_path / "stall", n=N_FRAMES, stall_after=39, stall=2.0)
    out = tmp_path / "run.trig"
    result = runner.invoke(app, ["caption", str(bag), "--checkpoint", str(ckpt), "--out", str(out),
                                 "--base", "urn:rsk:run:stall/"])
    assert result.exit_code == 0, result.output
    ds = Dataset()
    ds.parse(out, format="trig")
    g = ds.default_graph
    t = lambda i: (stamp_ns(i, 39, 2 * 10**9) - stamp_ns(0)) / 1e9  # noqa: E731 - frame i's stamp, s
    spans = {}
    for clip in g.subjects(RS.startFrame, None):
        first, last = int(g.value(clip, RS.startFrame)), int(g.value(clip, RS.endFrame))
        start, end = float(g.value(clip, RS.startSeconds)), float(g.value(clip, RS.endSeconds))
        assert start == pytest.approx(t(first), abs=1e-6) and end == pytest.approx(t(last), abs=1e-6), (first, last)
        pos = g.value(g.value(clip, TIME.hasBeginning), TIME.inTimePosition)
        assert float(g.value(pos, TIME.numericPosition)) == pytest.approx(t(first), abs=1e-6)
        spans[str(clip)] = (start, end)
    assert len(spans) == 4 and spans["urn:rsk:run:stall/clip/3"][0] == pytest.approx(3.5)  # not 45 / fps
    inside = t(39) + 1.0  # the middle of the stall
    assert t(39) < inside < t(40)
    result = runner.invoke(app, ["sparql", str(out), "SELECT ?g WHERE { GRAPH ?g { ?e a ?t } }", "--at", str(inside),
                                 "--emit", "csv"])
    assert result.exit_code == 0, result.output
    answered = set(result.stdout.split()[1:])
    assert answered == {c for c, (a, b) in spans.items() if a <= inside <= b} == {
        "urn:rsk:run:stall/clip/1", "urn:rsk:run:stall/clip/2"}


def test_realsense_bag_without_topic_uses_the_colour_stream(tmp_path, ckpt):
    bag = write_ros1(tmp_path / "d435i.bag", {
        "/device_0/sensor_0/Depth_0/image/data": "16UC1",
        "/device_0/sensor_1/Color_0/image/data": "rgb8",
    }, n=N_FRAMES)
    out = tmp_path / "run.trig"
    result = runner.invoke(app, ["caption", str(bag), "--checkpoint", str(ckpt), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert len(clip_stamps(out)) == 4


def test_bag_without_the_topic_lists_image_topics(tmp_path, ckpt):
    bag = write_ros1(tmp_path / "rec.bag", {"/left/image_raw": "rgb8", "/right/image_raw": "rgb8"}, n=5)
    result = runner.invoke(app, ["caption", str(bag), "--checkpoint", str(ckpt), "--topic", "/camera"])
    assert result.exit_code == 3
    assert "no image topic '/camera'; image topics are: /left/image_raw (Image, 5 msgs), /right/image_raw" in result.output
    result = runner.invoke(app, ["caption", str(bag), "--checkpoint", str(ckpt)])
    assert result.exit_code == 3
    assert "several image topics, pick one with --topic" in result.output


def test_unsupported_encoding_and_truncated_bag_are_one_line_errors(tmp_path, ckpt):
    depth = write_ros1(tmp_path / "depth.bag", {"/camera/depth": "16UC1"}, n=40)
    result = runner.invoke(app, ["caption", str(depth), "--topic", "/camera/depth", "--checkpoint", str(ckpt)])
    assert result.exit_code == 3
    assert "image encoding '16UC1' is not supported" in result.output
    full = write_ros1(tmp_path / "full.bag", {"/camera/image_raw": "rgb8"}, n=60).read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(full[: len(full) // 2])
    result = runner.invoke(app, ["caption", str(cut), "--checkpoint", str(ckpt)])
    assert result.exit_code == 3
    assert "truncated" in result.output
    assert len([line for line in result.output.splitlines() if line.startswith("rsk: error:")]) == 1


JSONL_KEYS = {"clip", "index", "run", "start_frame", "end_frame", "start", "end", "wallclock_start",
              "wallclock_end", "caption", "confidence", "token_probs", "event", "action", "roles",
              "entities", "parse_error", "violations", "expected_next", "named_by", "familiarity", "words",
              "anticipation", "picture"}


def test_jsonl_follows_the_documented_schema(tmp_path, ckpt):
    doc = (ROOT / "docs" / "robots.md").read_text()
    documented = {key for key in JSONL_KEYS if f"`{key}`" in doc}
    assert documented == JSONL_KEYS, "docs/robots.md must document every jsonl field"
    bag = write_ros1(tmp_path / "rec.bag", {"/camera/image_raw": "rgb8"}, n=N_FRAMES)
    result = runner.invoke(app, ["caption", str(bag), "--checkpoint", str(ckpt), "--emit", "jsonl",
                                 "--base", "urn:rsk:run:bag/"])
    assert result.exit_code == 0, result.output
    records = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [r["index"] for r in records] == [0, 1, 2, 3]
    first = records[0]
    assert set(first) == JSONL_KEYS
    assert first["caption"] == "wam grasp glass_cup"
    # the tiny model knows `grasp` but not `point`: what the wam would grasp, in its words
    assert [(a["action"], a["word"]) for a in first["anticipation"]] == [("grasp", "glass_cup")], first["anticipation"]
    assert first["action"] == str(RS.Grasping)
    assert first["roles"] == {"hasAgent": "urn:rsk:run:bag/entity/wam", "hasPatient": "urn:rsk:run:bag/entity/glass_cup"}
    assert first["entities"]["glass_cup"]["class"] == str(RS.GlassCup)
    assert first["wallclock_start"].startswith("2023-11-14T22:13:20")
    assert 0.0 <= first["confidence"] <= 1.0


def _count_clips(url: str) -> int:
    query = "PREFIX rs: <https://w3id.org/rsk/onto#> SELECT (COUNT(?c) AS ?n) WHERE { ?c a rs:Clip }"
    request = urllib.request.Request(url + "?" + urllib.parse.urlencode({"query": query}),
                                     headers={"Accept": "application/sparql-results+json"})
    with urllib.request.urlopen(request, timeout=10) as response:
        assert response.status == 200
        answer = json.loads(response.read())
    assert answer["head"]["vars"] == ["n"]
    return int(answer["results"]["bindings"][0]["n"]["value"])


def robot_loop():
    """The `held_now` function of the robot-side example in docs/robots.md, run as documented."""
    doc = (ROOT / "docs" / "robots.md").read_text()
    code = doc.split("```python\n", 1)[1].split("```", 1)[0]
    namespace: dict = {"__name__": "robot_loop"}
    exec(compile(code, "docs/robots.md", "exec"), namespace)
    return namespace["held_now"]


@pytest.mark.slow
@pytest.mark.server
def test_serve_answers_while_caption_writes(tmp_path, ckpt):
    store = tmp_path / "run.store"
    video = write_video(tmp_path / "long.mp4", n=300)  # 10 s at 30 fps, 19 clips
    server = start(store, port=0, init=True)
    try:
        assert served_write_url(store) == server.write_url
        writer = subprocess.Popen(
            [str(Path(sys.executable).with_name("rsk")), "caption", str(video), "--checkpoint", str(ckpt),
             "--store", str(store), "--realtime", "--no-progress"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        held_now = robot_loop()
        seen, held = [], []
        deadline = time.monotonic() + 120
        while writer.poll() is None and time.monotonic() < deadline:
            seen.append(_count_clips(server.query_url))
            held.append(held_now(server.query_url))
            time.sleep(0.5)
        out, err = writer.communicate(timeout=60)
        assert writer.returncode == 0, err
        seen.append(_count_clips(server.query_url))
        assert seen == sorted(seen), "the number of clips never goes down"
        # --realtime drops frames when the machine cannot keep up (a busy CI box): then fewer than the
        # 19 clips of the whole video, but the endpoint must still serve every clip the writer wrote.
        written = int(err.split("captioned ", 1)[1].split(" clips", 1)[0])
        assert seen[-1] == written
        assert written == 19 or "frames dropped to keep real time" in err
        assert len(set(seen)) >= min(3, written + 1), f"clips should arrive while the endpoint answers: {seen}"
        answers = [rows for rows in held + [held_now(server.query_url)] if rows]
        assert answers, "the documented robot loop found something held"
        assert all(agent == "wam" and obj == "glass_cup" and end > 0 for rows in answers for agent, obj, end in rows)
        refused = urllib.request.Request(server.query_url.replace("/query", "/update"), data=b"CLEAR ALL",
                                         headers={"Content-Type": "application/sparql-update"})
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(refused, timeout=10)
        assert info.value.code == 403
        assert _count_clips(server.query_url) == written  # the refused update changed nothing
    finally:
        server.stop()
    assert not (store / SERVE_FILE).exists()


def test_serve_port_in_use_is_one_line(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = runner.invoke(app, ["serve", str(tmp_path / "s"), "--port", str(port), "--duration", "0", "--init"])
    assert result.exit_code == 3
    assert f"127.0.0.1:{port} is already in use: pick another with --port" in result.output


def test_serve_refuses_a_file_as_store(tmp_path):
    not_a_store = tmp_path / "graph.trig"
    not_a_store.write_text("")
    result = runner.invoke(app, ["serve", str(not_a_store), "--port", "0", "--duration", "0"])
    assert result.exit_code == 2
    assert "not a store directory" in result.output
