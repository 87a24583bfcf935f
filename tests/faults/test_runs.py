"""No lost runs (issue 18, cases 9-11): SIGTERM as Ctrl-C, partial outputs kept, corrupt clip-log
records set aside one by one, merge all or nothing, outputs checked before work, no false 'wrote'.

Timing-free: a run is signalled once it has spent enough CPU (not wall-clock) time to have captioned
clips, or once its streamed output shows them, so a busy machine only makes these tests slower.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rdflib import Dataset, URIRef

from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.backends.embedded import EmbeddedStore
from rsk.kb.graph.backends.memory import MemoryStore
from rsk.kb.graph.cliplog import END_MARK, LOG_PREFIX, LOG_SUFFIX
from rsk.kb.graph.sources import merge
from rsk.kb.graph.store import open_store
from tests._proc import RSK, run_rsk
from tests.captioner._media import ROOT, sentence_checkpoint, write_video

RS = "https://w3id.org/rsk/onto#"
DEMO = ROOT / "examples" / "demo_graph.trig"
HUMAN = ROOT / "examples" / "demo_human.trig"
CLIP_COUNT = f"SELECT (COUNT(?c) AS ?n) WHERE {{ ?c a <{RS}Clip> }}"


@pytest.fixture(scope="module")
def media(tmp_path_factory):
    folder = tmp_path_factory.mktemp("faults")
    return {"ckpt": sentence_checkpoint(folder / "grasp.pt", "wam grasp glass_cup"),
            "long": write_video(folder / "long.mp4", n=1800),
            "one_frame": write_video(folder / "one.mp4", n=1)}


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        utime, stime = f.read().rsplit(")", 1)[1].split()[11:13]
    return (int(utime) + int(stime)) / os.sysconf("SC_CLK_TCK")


def caption(media, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, RSK_CACHE_DIR=os.environ.get("RSK_CACHE_DIR", str(ROOT / ".rsk-cache")))
    return subprocess.Popen([str(RSK), "caption", str(media["long"]), "--checkpoint", str(media["ckpt"]),
                             "--out", str(out), "--no-progress", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=interruptible)


def interruptible() -> None:
    """In the child: Ctrl-C (SIGINT) as at a terminal. A suite started in the background (`make test &`,
    nohup) ignores SIGINT, children inherit that, and Python then never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def clips_in(path: Path, fmt: str) -> int:
    ds = Dataset()
    ds.parse(path, format=fmt)
    return len(set(ds.subjects(URIRef(RS + "clipIndex"), None)))


def partial_of(out: Path) -> Path:
    """Where a run streams `out` before renaming it (the newest such file)."""
    found = sorted(out.parent.glob(f".{out.name}*partial"), key=lambda p: p.stat().st_mtime)
    return found[-1] if found else out.with_name(f".{out.name}.partial")


def streamed_clips(partial: Path) -> int:
    try:
        return partial.read_text().count("clipIndex")
    except OSError:
        return 0


# --- case 9: SIGTERM is Ctrl-C ----------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads CPU time from /proc")
def test_sigterm_during_caption_to_trig_keeps_the_clips(media, tmp_path):
    out = tmp_path / "run.trig"
    # A .trig is written at the end, so nothing shows when the first clip is in. What one clip costs
    # is measured instead, on this machine: a one-frame run (which also exports the checkpoint to
    # ONNX once: a fixed threshold of 6 s, export included, saw 0 clips on a busy machine).
    for _ in range(2):  # the second run costs what a run costs up to its first clip, export done
        warm = run_rsk("caption", media["one_frame"], "--checkpoint", media["ckpt"], "--out", tmp_path / "one.trig",
                       "--tail", "--no-progress", cpu=300, memory=8 << 30, wall=600,
                       env={"RSK_CACHE_DIR": os.environ.get("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))})
        assert warm.code == 0 and clips_in(tmp_path / "one.trig", "trig") == 1, warm.err
    proc = caption(media, out)
    deadline = time.monotonic() + 600
    while proc.poll() is None and cpu_seconds(proc.pid) < 3 * warm.cpu + 1 and time.monotonic() < deadline:
        time.sleep(0.2)  # first clip after ~1.5 s of CPU here; all 119 clips take ~25 s
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "interrupted" in err and "Traceback" not in err
    n = int(err.split("captioned ", 1)[1].split(" clips", 1)[0])
    assert n >= 1 and f"wrote {out}" in err
    assert clips_in(out, "trig") == n
    assert not list(tmp_path.glob(".*tmp"))


@pytest.mark.slow
def test_sigterm_during_caption_to_nquads_renames_the_partial(media, tmp_path):
    out = tmp_path / "run.nq"
    proc = caption(media, out)
    deadline = time.monotonic() + 300
    while proc.poll() is None and streamed_clips(partial_of(out)) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    partial = partial_of(out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert out.exists() and not partial.exists()
    assert clips_in(out, "nquads") >= 2


@pytest.mark.slow
def test_a_killed_runs_partial_is_never_overwritten_by_the_next_run(media, tmp_path):
    out = tmp_path / "run.nq"
    proc = caption(media, out)
    deadline = time.monotonic() + 300
    while proc.poll() is None and streamed_clips(partial_of(out)) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    stale = out.with_name(f".{out.name}.partial")  # the name an older rsk used for every run
    partial_of(out).replace(stale)
    kept = stale.read_bytes()
    assert kept
    run = run_rsk("caption", media["one_frame"], "--checkpoint", media["ckpt"], "--out", out, "--tail",
                  "--no-progress", cpu=120, memory=8 << 30)
    assert run.code == 0, run.err
    assert stale.read_bytes() == kept, "the interrupted run's clips are still there"
    assert f"rsk: note: {stale} holds the clips of an interrupted run" in run.err


# --- case 10: a corrupt clip-log segment ---------------------------------------------------------

class Recording(MemoryStore):
    """An in-memory store keeping every clip body it is given (to build a clip log by hand)."""

    def __init__(self):
        super().__init__()
        self.bodies: list[str] = []

    def append_clip(self, body: str, span) -> None:
        self.bodies.append(body)
        super().append_clip(body, span)


def test_a_corrupt_record_costs_only_itself_and_is_reported_until_repaired(tmp_path):
    source = Recording()
    dg = DynamicGraph(source, base="urn:rsk:run:log/")
    for k in range(6):
        dg.add_clip("wam grasp glass_cup", 15 * k, 15 * k + 29, 30.0)
    bodies = [b.encode() for b in source.bodies]
    assert len(bodies) == 6
    store_dir = tmp_path / "s"
    EmbeddedStore(store_dir).close()
    corrupt = b'<urn:rsk:run:log/clip/99> <urn:p> "unterminated .\n'
    data = b"".join(b + END_MARK for b in bodies[:3]) + corrupt + END_MARK + b"".join(b + END_MARK for b in bodies[3:])
    (store_dir / f"{LOG_PREFIX}{0:08d}{LOG_SUFFIX}").write_bytes(data)

    for _ in range(2):  # every open says so
        run = run_rsk("info", store_dir)
        assert run.code == 0, run.err
        assert "clips       6" in run.out  # the valid records before and after the bad one
        assert "1 clip-log record(s) could not be loaded and are set aside" in run.err
        assert "--repair" in run.err
    run = run_rsk("sparql", store_dir, CLIP_COUNT, "--emit", "csv", memory=4 << 30)
    assert run.code == 0 and run.out.split()[-1] == "6" and "set aside" in run.err

    run = run_rsk("info", store_dir, "--repair")
    assert run.code == 0, run.err
    moved = tmp_path / "s.set-aside.trig"
    assert f"moved 1 set-aside record(s) to {moved}" in run.err
    assert b"unterminated" in moved.read_bytes()
    run = run_rsk("info", store_dir)
    assert run.code == 0 and "set aside" not in run.err and "clips       6" in run.out


# --- case 11: outputs, merge -----------------------------------------------------------------------

def test_an_unwritable_out_is_refused_before_captioning(media, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    run = run_rsk("caption", media["long"], "--checkpoint", media["ckpt"], "--out", blocker / "run.trig",
                  "--no-progress", cpu=60, memory=8 << 30)
    assert run.code == 2 and run.one_line and "is a file, not a folder" in run.err
    assert run.cpu < 5, "refused before the 1,800 frames were captioned"


@pytest.mark.parametrize("argv", [
    ["sparql", str(DEMO), "ASK {{ ?s ?p ?o }}", "-o", "{bad}"],
    ["parse", "wam grasp glass_cup", "-o", "{bad}"],
    ["query", "glass_cup", "-o", "{bad}"],
    ["validate", str(DEMO), "-o", "{bad}"],
    ["draw", str(DEMO), "-o", "{bad}.dot"],
    ["view", str(DEMO), "-o", "{bad}"],
    ["merge", str(DEMO), "-o", "{bad}.trig"],
    # commands the merged branches added (issue 18 audit)
    ["episodes", str(DEMO), "-o", "{bad}"],
    ["ask", str(DEMO), "what did the wam pour into the glass_cup?", "-o", "{bad}"],
    ["validate", str(DEMO), "--layer", "steps", "-o", "{bad}"],
], ids=lambda a: " ".join(a[:1] + [x for x in a if x.startswith("--")]))
def test_unwritable_outputs_are_one_line(tmp_path, argv):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    run = run_rsk(*[a.format(bad=blocker / "out") for a in argv], cpu=60, memory=4 << 30)
    assert run.code == 2, run.err[-400:]
    assert run.one_line, run.err[-400:]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads CPU time from /proc")
def test_no_wrote_when_nothing_was_written(media, tmp_path):
    """Ctrl-C before the first clip: the summary must not claim a file. With --realtime and a
    window of 1,800 frames the first clip cannot come before 60 s of video have been read, so the
    signal goes at 4 s of CPU or 20 s of wall clock, whichever comes first (on a busy machine
    --realtime drops frames, and a stream read to its end before the signal would be shorter than
    one window: another error)."""
    out = tmp_path / "none.trig"
    proc = caption(media, out, "--realtime", "--window", "1800")
    started = time.monotonic()
    while proc.poll() is None and cpu_seconds(proc.pid) < 4.0 and time.monotonic() - started < 20:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert not out.exists()
    assert "wrote" not in err and "interrupted" in err


@pytest.mark.slow
def test_train_refuses_bad_overrides_before_any_work(tmp_path):
    data = tmp_path / "data"
    made = run_rsk("synth", "-o", data, "--videos", "1", "--size", "96x72", cpu=120, memory=8 << 30)
    assert made.code == 0, made.err
    for flag, value, words in (("--epochs", "-1", "at least 1"), ("--lr", "nan", "finite"),
                               ("--lr", "0", "above 0"), ("--batch-size", "0", "at least 1"),
                               ("--hidden", "0", "at least 1")):
        run = run_rsk("train", data, "--out", tmp_path / "model", "--preset", "tiny", flag, value, "--quiet",
                      cpu=300, memory=8 << 30)
        assert run.code == 2 and run.one_line and words in run.err, (flag, run.code, run.out[-300:], run.err[-300:])
        assert "best.pt" not in run.out
    assert not (tmp_path / "model").exists()


def test_merge_with_a_failing_source_leaves_out_as_it_was(tmp_path):
    store = tmp_path / "store"
    run = run_rsk("merge", DEMO, tmp_path / "missing.trig", "-o", store, memory=4 << 30)
    assert run.code == 3 and run.one_line
    assert not store.exists() and not list(tmp_path.glob(".store*")), "no partial store"
    run = run_rsk("merge", DEMO, "-o", store, memory=4 << 30)
    assert run.code == 0
    before = run_rsk("sparql", store, "SELECT (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } }", "--emit", "csv", memory=4 << 30).out
    broken = tmp_path / "broken.trig"
    broken.write_text("<urn:a> <urn:b> .")
    run = run_rsk("merge", HUMAN, broken, "-o", store, memory=4 << 30)
    assert run.code == 3 and run.one_line
    after = run_rsk("sparql", store, "SELECT (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } }", "--emit", "csv", memory=4 << 30).out
    assert after == before, "the human run was not half added"


def test_merging_a_run_twice_adds_nothing(tmp_path):
    once = tmp_path / "once.trig"
    once.write_bytes(merge(once, [DEMO])[1])
    twice = tmp_path / "twice.trig"
    report, data = merge(twice, [DEMO, DEMO])
    twice.write_bytes(data)
    a, b = open_store(once, read_only=True), open_store(twice, read_only=True)
    assert a.count() == b.count()  # G_e's blank nodes were not copied a second time
    assert report.skipped == ["urn:rsk:run:demo-wam/run"]
    store = tmp_path / "store"
    merge(store, [DEMO])
    n = open_store(store, read_only=True).count()
    report, _ = merge(store, [DEMO, HUMAN])
    assert report.skipped == ["urn:rsk:run:demo-wam/run"] and report.runs == 2
    run = run_rsk("merge", DEMO, "-o", store, memory=4 << 30)
    assert run.code == 0 and "already in" in run.err
    assert open_store(store, read_only=True).count() > n


def test_merge_into_an_unknown_suffix_makes_no_folder(tmp_path):
    run = run_rsk("merge", DEMO, "-o", tmp_path / "out.pdf", memory=4 << 30)
    assert run.code == 2 and run.one_line and "unknown graph file extension .pdf" in run.err
    run = run_rsk("merge", DEMO, "-o", tmp_path / "run.store", memory=4 << 30)
    assert run.code == 0 and (tmp_path / "run.store" / "CURRENT").exists()
    assert not (tmp_path / "out.pdf").exists()
