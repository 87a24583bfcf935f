"""rsk.kb.views.viewer and `rsk view`: the page's content, and the page itself in headless Chromium (CDP)."""
from __future__ import annotations

import base64
import json
import os
import re
import shutil
import struct
import subprocess
import time
import urllib.request
import zlib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rsk.cli.main import app
from rsk.kb.views.viewer import build_report

from ...conftest import ROOT
from .test_draw import demo_trig, write_demo

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed (apt-get install graphviz)")
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed (apt-get install chromium)")


def tiny_png(path: Path, shade: int, size: int = 7) -> Path:
    """A grey-level PNG written with zlib alone (an attention map stand-in)."""
    rows = b"".join(b"\x00" + bytes((shade + 9 * (x + y)) % 256 for x in range(size)) for y in range(size))
    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))
    return path


def page_data(page: str) -> dict:
    blob = re.search(r'<script type="application/json" id="rsk-data">(.*?)</script>', page, re.S).group(1)
    return json.loads(blob)


@pytest.fixture
def run_with_attention(tmp_path: Path) -> Path:
    (tmp_path / "att").mkdir()
    files = [f"att/{k}.png" for k in range(3)]
    for k, name in enumerate(files):
        tiny_png(tmp_path / name, 40 * k)
    return write_demo(tmp_path / "run.trig", 12, attention=files + ["att/missing.png"])


# --------------------------------------------------------------------------- the page, without a browser


@needs_dot
def test_page_is_one_offline_file(tmp_path: Path):
    page = build_report(write_demo(tmp_path / "r.trig", 8))
    assert page.startswith("<!DOCTYPE html>")
    # Nothing fetched: no external script, style, image or font.
    assert not re.search(r'<(script|link|img)[^>]+(src|href)="(https?:)?//', page)
    assert "@import" not in page and "url(http" not in page
    assert page.count("<script") == 2 and "<svg" in page and "RSK_" not in page
    data = page_data(page)
    assert [c["i"] for c in data["clips"]] == list(range(8))
    assert data["clips"][2]["cap"] == "wam pour cold_water from glass_cup to centric_bowl"
    assert ["cold_water", "pouredInto", "centric_bowl"] in data["clips"][2]["facts"]
    # Each lit id exists in the embedded SVG.
    ids = set(re.findall(r'<g id="([^"]+)" class="(?:node|edge)', page))
    for clip in data["clips"]:
        assert set(clip["n"]) | set(clip["d"]) <= ids


@needs_dot
def test_answers_are_computed_with_sparql(tmp_path: Path):
    data = page_data(build_report(write_demo(tmp_path / "r.trig", 100)))
    held = {q["question"]: q for q in data["answers"]}["What is held, by whom, and when?"]
    assert held["columns"] == ["agent", "object", "clips", "from", "to"]
    assert ["wam", "glass_cup", 13, 1.0, 98.0] in held["rows"]
    assert ["wam", "plastic_bottle", 12, 5.0, 94.0] in held["rows"]
    poured = {q["question"]: q for q in data["answers"]}["What was poured where?"]
    assert ["cold_water", "glass_cup", "centric_bowl", 13, 2.0, 99.0] in poured["rows"]
    low = {q["question"]: q for q in data["answers"]}["Which captions is the model least sure of?"]
    confidences = [row[2] for row in low["rows"]]
    assert len(confidences) == 5 and confidences == sorted(confidences)


@needs_dot
def test_attention_maps_are_inlined(run_with_attention: Path):
    data = page_data(build_report(run_with_attention))
    assert len(data["images"]) == 3 and all(i.startswith("data:image/png;base64,") for i in data["images"])
    assert base64.b64decode(data["images"][1].split(",", 1)[1]) == (run_with_attention.parent / "att/1.png").read_bytes()
    assert [c["att"] for c in data["clips"][:5]] == [0, 1, 2, None, 0]
    assert data["missingImages"] == 3  # clips 3, 7 and 11 name att/missing.png


@needs_dot
def test_cli_view(tmp_path: Path):
    src = write_demo(tmp_path / "r.trig", 6)
    out = tmp_path / "out" / "report.html"
    result = CliRunner().invoke(app, ["view", str(src), "-o", str(out), "--title", "demo run"])
    assert result.exit_code == 0, result.output
    assert "<title>demo run · 6 clips · 0.00–6.00 s</title>" in out.read_text()
    result = CliRunner().invoke(app, ["view", str(tmp_path / "nope.trig"), "-o", str(out)])
    assert result.exit_code == 3 and "nope.trig" in result.output
    assert "demo run" in out.read_text()  # the earlier report is left alone


def test_the_page_is_the_same_bytes_in_every_run(tmp_path: Path):
    """The clip at which each node first shows was filled in set order, so the page's bytes changed with
    the process's string hashes (PYTHONHASHSEED) for the same graph: a viewer under version control
    showed a diff on every rebuild."""
    import sys

    src = ROOT / "examples" / "demo_graph.trig"
    pages = []
    for seed in ("1", "2", "3"):
        out = tmp_path / f"page{seed}.html"
        subprocess.run([sys.executable, "-m", "rsk.cli", "view", str(src), "-o", str(out)], check=True,
                       env={**os.environ, "PYTHONHASHSEED": seed}, capture_output=True, timeout=600)
        pages.append(out.read_bytes())
    assert pages[0] == pages[1] == pages[2]


@needs_dot
def test_steps_and_tasks_lie_over_their_clips(tmp_path: Path):
    data = page_data(build_report(write_demo(tmp_path / "r.trig", 12)))
    clips, steps, tasks = data["clips"], data["steps"], data["tasks"]
    assert data["derived"] is True  # the source has no steps: smoothed in memory, the file left alone
    assert "rs:Step" not in (tmp_path / "r.trig").read_text()
    # every clip lies under one step; the steps follow each other over the clips
    assert len(data["clipStep"]) == len(clips) and -1 not in data["clipStep"]
    for k, j in enumerate(data["clipStep"]):
        assert steps[j]["a"] <= k <= steps[j]["b"]
    assert [(s["a"], s["b"]) for s in steps] == sorted((s["a"], s["b"]) for s in steps)
    assert all(a["b"] + 1 == b["a"] for a, b in zip(steps, steps[1:]))
    assert [s["act"] for s in steps[:4]] == ["Grasping", "Holding", "Pouring", "Releasing"]
    assert steps[0]["text"] == clips[0]["cap"] == "wam grasp glass_cup"
    # tasks above them, typed by the ontology, with their roles
    assert [t["type"] for t in tasks] == ["PouringTask", "TransportTask", "PouringTask"]
    assert tasks[0]["roles"] == {"hasAgent": "wam", "hasPatient": "cold_water", "hasSource": "glass_cup",
                                 "hasDestination": "centric_bowl"}
    for t, task in enumerate(tasks):
        assert all(steps[m]["task"] == t for m in task["steps"])
        assert (task["a"], task["b"]) == (steps[task["steps"][0]]["a"], steps[task["steps"][-1]]["b"])


@needs_dot
def test_steps_written_in_the_source_are_read_not_derived(tmp_path: Path):
    src = write_demo(tmp_path / "r.trig", 12)
    with_steps = tmp_path / "r-episodes.trig"
    result = CliRunner().invoke(app, ["episodes", str(src), "--emit", "trig", "-o", str(with_steps)])
    assert result.exit_code == 0, result.output
    plain, read = page_data(build_report(src)), page_data(build_report(with_steps))
    assert read["derived"] is False
    assert len(read["clips"]) == len(plain["clips"]) == 12  # steps and tasks have times but are no clips
    assert read["answers"] == plain["answers"]  # the standard questions count clips, not steps
    assert [s["text"] for s in read["steps"]] == [s["text"] for s in plain["steps"]]
    window = page_data(build_report(with_steps, between=(4, 8)))
    assert len(window["clips"]) == 4 and all(0 <= s["a"] <= s["b"] < 4 for s in window["steps"])
    assert -1 not in window["clipStep"] and [s["i"] for s in window["steps"]] == \
        [s["i"] for s in read["steps"] if s["a"] <= 7 and s["b"] >= 4]


# --------------------------------------------------------------------------- the page in Chromium


class Chromium:
    """Headless Chromium driven over the DevTools protocol (websocket-client), one page."""

    def __init__(self, profile: Path, width: int = 1400, height: int = 900):
        import websocket

        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio", f"--user-data-dir={profile}",
             "--remote-debugging-port=0", f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().count("\n") >= 1):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                pytest.fail("Chromium did not start (no DevToolsActivePort)")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
        page = next(t for t in targets if t["type"] == "page")
        self.ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=30, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict] = []
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        self.call("Page.enable")

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise AssertionError(f"{method}: {msg['error']}")
                return msg["result"]
            self.events.append(msg)

    def wait_event(self, method: str, timeout: float = 30) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, ev in enumerate(self.events):
                if ev.get("method") == method:
                    return self.events.pop(i)
            self.events.append(json.loads(self.ws.recv()))
        raise AssertionError(f"no {method} within {timeout} s")

    def open(self, path: Path) -> float:
        """Navigate to a file and wait for the load event; the seconds it took."""
        self.events.clear()
        t0 = time.perf_counter()
        self.call("Page.navigate", url=path.resolve().as_uri())
        self.wait_event("Page.loadEventFired")
        return time.perf_counter() - t0

    def js(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise AssertionError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def click(self, selector: str) -> None:
        """A real mouse click at the centre of the element (scrolled into view first)."""
        box = self.js(f"(() => {{ const e = document.querySelector({json.dumps(selector)}); e.scrollIntoView({{block: 'nearest'}});"
                      " const r = e.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        self.mouse_at(*box)

    def mouse_at(self, x: float, y: float) -> None:
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def screenshot(self, path: Path) -> bytes:
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        path.write_bytes(png)
        return png

    def close(self) -> None:
        ws = getattr(self, "ws", None)
        if ws is not None:
            ws.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


@pytest.fixture(scope="module")
def chromium(tmp_path_factory: pytest.TempPathFactory):
    """One browser for the module's page tests (starting Chromium costs about 1.5 s here)."""
    pytest.importorskip("websocket", reason="websocket-client not installed (pip install -e '.[test]')")
    browser_ = Chromium(tmp_path_factory.mktemp("profile"))
    yield browser_
    browser_.close()


@pytest.fixture
def fresh_chromium(tmp_path: Path):
    """A browser of its own, with an empty profile: for timing a page's first open."""
    pytest.importorskip("websocket", reason="websocket-client not installed (pip install -e '.[test]')")
    browser_ = Chromium(tmp_path / "profile")
    yield browser_
    browser_.close()


LIT = "JSON.stringify([...document.querySelectorAll('#graph .now')].map(e => e.id).sort())"


@pytest.mark.browser
@needs_dot
@needs_chromium
def test_page_in_chromium(tmp_path: Path, chromium: Chromium, run_with_attention: Path):
    report = tmp_path / "report.html"
    report.write_text(build_report(run_with_attention))
    chromium.open(report)
    assert chromium.js("document.body.dataset.ready") == "1"
    # The timeline has one entry per clip, with its caption and confidence.
    assert chromium.js("document.querySelectorAll('#timeline li.clip').length") == 12
    assert chromium.js("document.querySelector('#timeline li:nth-child(3) .c').textContent") == \
        "wam pour cold_water from glass_cup to centric_bowl"
    assert re.fullmatch(r"0\.\d\d", chromium.js("document.querySelector('#timeline li:nth-child(3) .p').textContent"))
    assert chromium.js("document.body.dataset.selected") == "0"
    first = json.loads(chromium.js(LIT))
    assert "e_wam" in first and "e_glass_cup" in first and "a_Grasping" in first
    # Clicking a clip (a real mouse event) lights that clip's graph.
    chromium.click("#timeline li:nth-child(3)")
    assert chromium.js("document.body.dataset.selected") == "2"
    pour = json.loads(chromium.js(LIT))
    assert pour != first and {"a_Pouring", "e_cold_water", "e_centric_bowl"} <= set(pour)
    assert "a_Grasping" not in pour
    assert chromium.js("document.querySelector('#graph #a_Grasping').classList.contains('past')")
    assert chromium.js("document.querySelector('#graph #e_glass_mug').classList.contains('future')")
    assert chromium.js("document.querySelector('#detail img').src").startswith("data:image/png;base64,")
    # Dragging the time slider to a later moment changes the graph again.
    box = chromium.js("(() => { const r = document.getElementById('slider').getBoundingClientRect(); return [r.x, r.y + r.height / 2, r.width]; })()")
    x0, y, width = box
    chromium.call("Input.dispatchMouseEvent", type="mousePressed", x=x0 + 4, y=y, button="left", clickCount=1)
    for frac in (0.2, 0.4, 0.55):
        chromium.call("Input.dispatchMouseEvent", type="mouseMoved", x=x0 + frac * width, y=y, button="left")
    chromium.call("Input.dispatchMouseEvent", type="mouseReleased", x=x0 + 0.55 * width, y=y, button="left", clickCount=1)
    later = int(chromium.js("document.body.dataset.selected"))
    assert 4 <= later <= 8, later
    assert json.loads(chromium.js(LIT)) != pour
    assert "e_plastic_bottle" in json.loads(chromium.js(LIT)) or later not in range(4, 8)
    # The keyboard steps through clips.
    chromium.call("Input.dispatchKeyEvent", type="keyDown", key="End", code="End", windowsVirtualKeyCode=35)
    assert chromium.js("document.body.dataset.selected") == "11"
    # The answers are on the page.
    assert "glass_cup" in chromium.js("document.getElementById('answers').textContent")
    # The wheel zooms the graph.
    box = chromium.js("(() => { const r = document.getElementById('graph-svg').getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })()")
    view0 = chromium.js("document.getElementById('graph-svg').getAttribute('viewBox')")
    chromium.call("Input.dispatchMouseEvent", type="mouseWheel", x=box[0], y=box[1], deltaX=0, deltaY=-120)
    view1 = chromium.js("document.getElementById('graph-svg').getAttribute('viewBox')")
    assert float(view1.split()[2]) < float(view0.split()[2])
    # Steps and tasks: bars over the clips; clicking one shows its first clip, whose step and task are lit
    data = page_data(report.read_text())
    assert chromium.js("document.querySelectorAll('#step-lane .bar').length") == len(data["steps"]) > 0
    assert chromium.js("document.querySelectorAll('#task-lane .bar').length") == len(data["tasks"]) == 3
    j = data["tasks"][1]["steps"][1]  # the second step of the second task
    step = data["steps"][j]
    chromium.click(f"#step-lane .bar:nth-child({j + 1})")
    assert chromium.js("document.body.dataset.selected") == str(step["a"])
    assert chromium.js("document.querySelector('#step-lane .bar.now').textContent") == step["text"]
    assert chromium.js("document.querySelector('#task-lane .bar.now') === document.querySelector('#task-lane .bar:nth-child(2)')")
    assert "agent wam" in chromium.js("document.querySelector('#detail .task').textContent")
    assert f"Step {step['i']} " in chromium.js("document.querySelector('#detail .step').textContent")
    left, width = chromium.js("(() => { const r = document.querySelector('#step-lane .bar.now').getBoundingClientRect(); return [r.x, r.width]; })()")
    strip = chromium.js("(() => { const r = document.getElementById('strip').getBoundingClientRect(); return [r.x, r.width]; })()")
    clip_width = strip[1] / len(data["clips"])  # the bar lies over its clips' bars in the confidence strip
    assert abs(left - (strip[0] + step["a"] * clip_width)) < 2 and abs(width - (step["b"] - step["a"] + 1) * clip_width) < 2
    png = chromium.screenshot(tmp_path / "viewer.png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    if os.environ.get("RSK_VIEWER_SCREENSHOT_ATTENTION"):
        shutil.copy(tmp_path / "viewer.png", os.environ["RSK_VIEWER_SCREENSHOT_ATTENTION"])


@pytest.mark.browser
@needs_dot
@needs_chromium
def test_demo_graph_in_chromium(tmp_path: Path, chromium: Chromium):
    demo = ROOT / "examples" / "demo_graph.trig"
    if not demo.exists():
        pytest.skip(f"{demo} not present")
    report = tmp_path / "demo.html"
    report.write_text(build_report(demo))
    clips = page_data(report.read_text())["clips"]
    chromium.open(report)
    assert chromium.js("document.querySelectorAll('#timeline li.clip').length") == len(clips)
    pour = next(k for k, c in enumerate(clips) if " pour " in f" {c['cap']} ")
    before = chromium.js(LIT)
    chromium.click(f"#timeline li:nth-child({pour + 1})")
    assert chromium.js("document.body.dataset.selected") == str(pour)
    assert chromium.js(LIT) != before and "a_Pouring" in json.loads(chromium.js(LIT))
    png = chromium.screenshot(tmp_path / "viewer.png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    if os.environ.get("RSK_VIEWER_SCREENSHOT"):  # how docs/images/viewer.png is made
        shutil.copy(tmp_path / "viewer.png", os.environ["RSK_VIEWER_SCREENSHOT"])


@pytest.mark.slow
@pytest.mark.browser
@needs_dot
@needs_chromium
def test_thousand_clips_open_in_under_two_seconds(tmp_path: Path, fresh_chromium: Chromium):
    chromium = fresh_chromium
    src = tmp_path / "big.trig"
    src.write_text(demo_trig(1000))
    report = tmp_path / "big.html"
    report.write_text(build_report(src))
    # The first open of the page in a fresh browser, from navigation to the first frame drawn
    # after the page's script has built the timeline and lit clip 0.
    t0 = time.perf_counter()
    seconds = chromium.open(report)
    deadline = time.monotonic() + 10
    while not chromium.js("document.body.dataset.painted") and time.monotonic() < deadline:
        time.sleep(0.01)
    wall = time.perf_counter() - t0
    timings = chromium.js("window.rsk.timings")
    assert chromium.js("document.querySelectorAll('#timeline li.clip').length") == 1000
    assert timings["painted"] < 2000 and wall < 2.0, (timings, wall)
    print(f"1000 clips, {report.stat().st_size / 1e6:.2f} MB: load event {seconds:.3f} s, script done "
          f"{timings['ready']:.0f} ms, first frame {timings['painted']:.0f} ms, wall {wall:.3f} s")
    before = chromium.js(LIT)
    chromium.click("#timeline li:nth-child(999)")
    assert chromium.js("document.body.dataset.selected") == "998" and chromium.js(LIT) != before


@needs_dot
def test_window_report_answers_for_the_window_only(tmp_path: Path):
    data = page_data(build_report(write_demo(tmp_path / "r.trig", 100), between=(0, 8)))
    assert len(data["clips"]) == 8
    held = {q["question"]: q for q in data["answers"]}["What is held, by whom, and when?"]
    assert held["rows"] == [["wam", "glass_cup", 1, 1.0, 2.0], ["wam", "plastic_bottle", 1, 5.0, 6.0]]


@needs_dot
def test_same_answers_from_rdflib_and_from_a_store_directory(tmp_path: Path):
    from rdflib import Dataset

    from rsk.kb.graph.dynamic_graph import DynamicGraph

    with DynamicGraph(tmp_path / "store", base="urn:rsk:run:viewtest/") as dg:
        for k, caption in enumerate(["human grasp glass_cup", "human hold glass_cup",
                                     "human pour cold_water from glass_cup to centric_bowl", "human release glass_cup"]):
            dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.8)
    out = tmp_path / "store.html"
    result = CliRunner().invoke(app, ["view", str(tmp_path / "store"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    from_store = page_data(out.read_text())
    assert len(from_store["clips"]) == 4
    poured = [q for q in from_store["answers"] if q["question"] == "What was poured where?"][0]
    assert poured["rows"] == [["cold_water", "glass_cup", "centric_bowl", 1, 1.0, 1.967]]
    ds = Dataset()
    ds.parse(write_demo(tmp_path / "r.trig", 8), format="trig")
    from_file = page_data(build_report(tmp_path / "r.trig"))
    from_rdflib = page_data(build_report(ds))
    assert from_rdflib["answers"] == from_file["answers"]
    assert [c["n"] for c in from_rdflib["clips"]] == [c["n"] for c in from_file["clips"]]


@needs_dot
def test_captions_cannot_break_out_of_the_page(tmp_path: Path):
    text = demo_trig(2).replace('rs:captionText "wam grasp glass_cup"',
                                'rs:captionText "</script><script>alert(1)</script> & <b>"')
    src = tmp_path / "evil.trig"
    src.write_text(text)
    page = build_report(src, title="<i>run</i>")
    assert page.count("<script") == 2 and "<i>run</i>" not in page
    assert page_data(page)["clips"][0]["cap"] == "</script><script>alert(1)</script> & <b>"


@pytest.mark.slow
@pytest.mark.server
@needs_dot
def test_view_and_draw_an_endpoint(tmp_path: Path):
    """`rsk view URL` and `rsk draw URL` on a real Oxigraph server (the `oxigraph` PyPI package)."""
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    from ..graph.test_remote_store import OXIGRAPH, Oxigraph

    if not OXIGRAPH.exists():
        pytest.skip(f"{OXIGRAPH} missing (pip install oxigraph)")
    server = Oxigraph(tmp_path / "served").start()
    try:
        dg = DynamicGraph(server.url, base="urn:rsk:run:endpoint/")
        for k, caption in enumerate(["wam grasp glass_cup", "wam pour cold_water from glass_cup to centric_bowl"]):
            dg.add_clip(caption, 15 * k, 15 * k + 29, 30.0, confidence=0.9)
        dg.close()
        out = tmp_path / "endpoint.html"
        result = CliRunner().invoke(app, ["view", server.url, "-o", str(out)])
        assert result.exit_code == 0, result.output
        data = page_data(out.read_text())
        assert [c["cap"] for c in data["clips"]][1] == "wam pour cold_water from glass_cup to centric_bowl"
        poured = [q for q in data["answers"] if q["question"] == "What was poured where?"][0]
        assert poured["rows"][0][:3] == ["cold_water", "glass_cup", "centric_bowl"]
        result = CliRunner().invoke(app, ["draw", server.url, "--at", "0.6"])
        assert result.exit_code == 0 and "e_wam -> e_cold_water" in result.output
    finally:
        server.stop()
