"""The one-line contract (issue 18, cases 12-13): every bad option or value is one `rsk: error:` line
with its documented exit code: no traceback, no typer panel, no third-party warning before it."""
from __future__ import annotations

import http.server
import threading

import pytest
from typer.testing import CliRunner

from rsk.cli.main import app
from tests._proc import run_rsk
from tests.conftest import ROOT

DEMO = str(ROOT / "examples" / "demo_graph.trig")
VIDEO = str(ROOT / "examples" / "pour.mp4")
ASK = "ASK { ?s ?p ?o }"


@pytest.mark.parametrize("argv, code, words", [
    # values typer accepts and rsk must refuse
    (["sparql", DEMO, ASK, "--timeout", "nan"], 2, "--timeout nan: must be a finite number"),
    (["sparql", DEMO, ASK, "--timeout", "inf"], 2, "--timeout inf: must be a finite number"),
    (["sparql", DEMO, ASK, "--timeout", "1e308"], 2, "--timeout 1e308"),
    (["sparql", DEMO, ASK, "--timeout", "1e9"], 2, "at most 604800"),
    (["sparql", DEMO, ASK, "--at", "nan"], 2, "--at nan"),
    (["serve", "x", "--port", "-1"], 2, "--port -1: must be 0-65535"),
    (["serve", "x", "--port", "70000"], 2, "--port 70000: must be 0-65535"),
    (["serve", "x", "--duration", "inf"], 2, "--duration inf"),
    (["caption", VIDEO, "--window", "100000000000"], 2, "--window 100000000000: must be 1-3600"),
    (["parse", "wam grasp glass_cup", "--base", "not an iri"], 2, "--base 'not an iri': not an IRI"),
    (["train", "data", "--lr", "nan"], 2, "--lr nan"),
    (["train", "data", "--batch-size", "0"], 2, "--batch-size 0"),
    (["train", "data", "--hidden", "0"], 2, "--hidden 0"),
    # what typer itself rejects: one line, not a usage line and a boxed panel
    (["sparql"], 2, "`rsk sparql` needs SOURCE"),
    (["sparql", DEMO, ASK, "--emit", "xml"], 2, "--emit xml: must be one of table, csv, tsv, json"),
    (["sparql", DEMO, ASK, "--nope"], 2, "`rsk sparql` has no option --nope"),
    (["serve", "x", "--port", "abc"], 2, "--port abc: must be a whole number"),
    (["sparql", DEMO, ASK, "--between", "1"], 2, "requires 2 arguments"),
    (["no-such-command"], 2, "no such command"),
    (["query", "glass_cup", "--depth", "0"], 2, "--depth 0: must be at least 1"),
    # a refused argument before any work: no empty progress bar
    (["synth", "-o", "{tmp}/data", "--split", "bogus"], 2, "unknown split"),
    (["synth", "-o", "{tmp}/data", "--videos", "0"], 2, "--videos 0"),
    # third-party warnings: OpenCV's camera log, torch's loader
    (["caption", "7", "-o", "{tmp}/cam.trig"], 3, "camera 7 did not open"),
])
def test_one_line(tmp_path, argv, code, words):
    run = run_rsk(*[a.replace("{tmp}", str(tmp_path)) for a in argv], cpu=60, memory=8 << 30)
    assert run.code == code, run.err[-500:]
    assert run.one_line, run.err[-500:]
    assert words in run.err
    assert not (tmp_path / "data").exists()


def test_an_old_format_checkpoint_is_one_line(tmp_path):
    import torch

    old = tmp_path / "old.pt"
    torch.save({"kind": "rsk.captioner.seq2seq", "format": 0, "state_dict": {}}, old,
               _use_new_zipfile_serialization=False)
    run = run_rsk("caption", VIDEO, "--checkpoint", old, "-o", tmp_path / "x.trig", cpu=60, memory=8 << 30)
    assert run.code == 3 and run.one_line and "checkpoint format 0" in run.err, run.err


def test_an_endpoint_that_does_not_speak_sparql_is_one_line():
    class Page(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_POST(self):  # noqa: N802
            body = b"<html><body>Welcome to the router</body></html>"
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Page)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/sparql"
        for argv in (["sparql", url, ASK], ["info", url], ["sparql", url, "CONSTRUCT WHERE { ?s ?p ?o }"]):
            run = run_rsk(*argv)
            assert run.code == 3 and run.one_line and "is it a SPARQL endpoint?" in run.err, run.err
    finally:
        server.shutdown()
        server.server_close()


def test_the_cli_runner_sees_the_same_line():
    """Tests and docs go through CliRunner: the handler is on the group, so it applies there too."""
    result = CliRunner().invoke(app, ["serve", "x", "--port", "-1"])
    assert result.exit_code == 2
    assert result.output.strip() == "rsk: error: --port -1: must be 0-65535"


def test_help_and_version_are_untouched():
    assert run_rsk("--version").out.startswith("rsk ")
    run = run_rsk("sparql", "--help")
    assert run.code == 0 and "--allow-service" in run.out
    run = run_rsk()
    assert "Usage" in run.out and run.code == 2


# --- a graph that parses but says odd things about its clips (issue 18 audit after the merges) ------

def odd_clips(tmp_path, name: str) -> str:
    import re

    text = (ROOT / "examples" / "demo_graph.trig").read_text()
    text = {"index": lambda t: re.sub(r"rs:clipIndex \d+", 'rs:clipIndex "abc"', t, count=3),
            "time": lambda t: re.sub(r'rs:startSeconds "?[0-9.e+-]+"?(\^\^xsd:double)?',
                                     'rs:startSeconds "NaN"^^xsd:double', t, count=5),
            "confidence": lambda t: re.sub(r"rs:confidence [^;]+;", 'rs:confidence "high" ;', t)}[name](text)
    path = tmp_path / f"odd-{name}.trig"
    path.write_text(text)
    return str(path)


@pytest.mark.slow
@pytest.mark.parametrize("name, words", [("index", "is not a whole number"), ("time", "is not a finite number"),
                                         ("confidence", "is not a finite number")])
@pytest.mark.parametrize("argv", [
    ["episodes", "{g}"],
    ["ask", "{g}", "what did the wam pour into the glass_cup?"],
    ["validate", "{g}", "--layer", "steps"],
    ["view", "{g}", "-o", "{tmp}/v.html"],
    ["draw", "{g}", "-o", "{tmp}/g.dot"],
], ids=lambda a: a[0] if isinstance(a, list) else a)
def test_odd_clip_values_are_one_line(tmp_path, name, words, argv):
    """Before: ValueError tracebacks (`int('abc')`, `int(nan)`, `float('high')`) in the episode reader and
    the viewer's clip reader, new ways in through rsk episodes/ask and the viewer's steps."""
    graph = odd_clips(tmp_path, name)
    run = run_rsk(*[a.format(g=graph, tmp=tmp_path) for a in argv], cpu=60, memory=4 << 30)
    assert run.code == 3, (run.code, run.err[-500:])
    assert run.one_line and words in run.err and "urn:rsk:run:demo-wam/clip/" in run.err, run.err[-500:]
    assert not (tmp_path / "v.html").exists()
