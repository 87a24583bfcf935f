"""`rsk serve` as an attacker and a careless user meet it (issue 18, cases 1-5).

The endpoint must survive the deep query, the SERVICE probe, a 2 GB answer and a forged note, with
its memory under a stated cap (docs/security.md) and its store intact.
"""
from __future__ import annotations

import contextlib
import http.server
import json
import os
import signal
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from rsk.errors import StoreError, UsageError
from rsk.kb.graph.serve import LOCK_FILE, SERVE_FILE, Limits, served_remote, serve_store, start
from rsk.kb.graph.sources import merge
from rsk.kb.graph.store import open_store
from tests._proc import RSK, run_rsk
from tests.conftest import ROOT

pytestmark = pytest.mark.server

DEMO = ROOT / "examples" / "demo_graph.trig"
HUMAN = ROOT / "examples" / "demo_human.trig"
COUNT = "SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }"
DEMO_QUADS = open_store(DEMO, read_only=True).count()  # every quad of the demo run, default graph included
SERVE_CAP = 400 << 20  # rsk serve and its Oxigraph server together, while answering 2 GB (docs/security.md)


def make_store(path: Path) -> Path:
    merge(path, [DEMO])
    return path


def post(url: str, query: str, headers: dict | None = None, content_type: str = "application/x-www-form-urlencoded",
         timeout: float = 60) -> tuple[int, bytes]:
    data = urllib.parse.urlencode({"query": query}).encode() if content_type.endswith("urlencoded") else query.encode()
    request = urllib.request.Request(url, data=data, headers={"Content-Type": content_type,
                                                              "Accept": "application/sparql-results+json", **(headers or {})})
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def count(url: str) -> int:
    status, body = post(url, COUNT)
    assert status == 200, body
    return int(json.loads(body)["results"]["bindings"][0]["n"]["value"])


class Trap:
    """A listener that records every connection: where a probe or a forged note would send data."""

    def __init__(self):
        self.hits: list[bytes] = []
        trap = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def _any(self):
                length = int(self.headers.get("Content-Length") or 0)
                trap.hits.append(self.requestline.encode() + b"\n" + self.rfile.read(length))
                self.send_response(200)
                self.send_header("Content-Length", "0")
                self.end_headers()

            do_GET = do_POST = do_PUT = _any

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def trap():
    t = Trap()
    yield t
    t.close()


class Served:
    """`rsk serve` in a child process, as a user runs it (its default limits)."""

    def __init__(self, store: Path):
        self.store = store
        self.proc, self.query_url = _serve(store)
        self.write_url = json.loads((store / SERVE_FILE).read_text())["write_url"]

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=60)


@pytest.fixture
def served(tmp_path):
    server = Served(make_store(tmp_path / "s"))
    yield server
    server.stop()


def test_limits_in_process(tmp_path):
    """The library's own endpoint, with tighter limits: the same refusals, a cut answer."""
    with serve_store(make_store(tmp_path / "s"), port=0, limits=Limits(timeout=10, max_result_bytes=1 << 20)) as server:
        status, _ = post(server.query_url, "SELECT * WHERE " + "{ " * 100 + "?s ?p ?o" + " }" * 100)
        assert status == 400
        with pytest.raises(Exception):
            post(server.query_url, "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f }")
        assert server.counters.truncated == 1 and server.counters.refused == 1
        assert served_remote(server.store).url == server.write_url


# --- case 1: the deep query -------------------------------------------------------------------------

def test_deep_query_is_refused_and_the_server_lives_on(served):
    deep = "SELECT * WHERE " + "{ " * 5000 + "?s ?p ?o" + " }" * 5000
    status, body = post(served.query_url, deep)
    assert status == 400 and b"over the limit of 64" in body
    status, body = post(served.query_url, deep, content_type="application/sparql-query")
    assert status == 400
    assert served.proc.poll() is None, "rsk serve is still up"
    assert count(served.query_url) == DEMO_QUADS
    # a writer goes on writing through the server
    merge(served.store, [HUMAN])
    assert count(served.query_url) > DEMO_QUADS


# --- case 2: SERVICE, Host, Origin, content types, a public bind -----------------------------------

def test_service_probe_reaches_nothing(served, trap):
    probe = f"SELECT * WHERE {{ SERVICE <{trap.url}/sparql> {{ ?s ?p ?o }} }}"
    status, body = post(served.query_url, probe)
    assert status == 400 and b"SERVICE" in body
    status, _ = post(served.query_url, probe.replace("SERVICE", "service"))
    assert status == 400
    time.sleep(0.5)
    assert trap.hits == []


@pytest.mark.parametrize("headers, content_type, code", [
    ({"Origin": "https://evil.example"}, "application/x-www-form-urlencoded", 403),  # a page's form POST
    ({"Origin": "null"}, "application/x-www-form-urlencoded", 403),  # a sandboxed page
    ({"Sec-Fetch-Site": "cross-site"}, "application/x-www-form-urlencoded", 403),
    ({"Host": "evil.example"}, "application/x-www-form-urlencoded", 403),  # DNS rebinding
    ({}, "text/plain", 415),  # the other content type a form may send
    ({}, "multipart/form-data; boundary=x", 415),
    ({}, "application/sparql-update", 403),
])
def test_requests_a_web_page_could_make_are_refused(served, headers, content_type, code):
    status, _ = post(served.query_url, "ASK { ?s ?p ?o }", headers=headers, content_type=content_type)
    assert status == code


def test_updates_are_refused_everywhere_on_the_public_port(served):
    for body in ("update=DROP+ALL", "query=ASK%7B%7D&update=DROP+ALL"):
        request = urllib.request.Request(served.query_url, data=body.encode(),
                                         headers={"Content-Type": "application/x-www-form-urlencoded"})
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(request, timeout=30)
        assert info.value.code == 403
    for path in ("/update", "/store"):
        request = urllib.request.Request(served.query_url.replace("/query", path), data=b"DROP ALL",
                                         headers={"Content-Type": "application/sparql-update"})
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(request, timeout=30)
    assert count(served.query_url) == DEMO_QUADS


def test_the_private_port_wants_the_token(served):
    request = urllib.request.Request(served.write_url + "/update", data=b"update=DROP+ALL",
                                     headers={"Content-Type": "application/x-www-form-urlencoded"})
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(request, timeout=30)
    assert info.value.code == 401
    assert count(served.query_url) == DEMO_QUADS
    note = served.store / SERVE_FILE
    assert note.stat().st_mode & 0o777 == 0o600


def test_a_non_loopback_bind_needs_public(tmp_path):
    store = make_store(tmp_path / "s")
    with pytest.raises(UsageError, match="--public"):
        start(store, bind="0.0.0.0", port=0)
    run = run_rsk("serve", store, "--bind", "0.0.0.0", "--port", "0", "--duration", "0")
    assert run.code == 2 and run.one_line and "--public" in run.err
    run = run_rsk("serve", store, "--bind", "0.0.0.0", "--port", "0", "--duration", "0", "--public")
    assert run.code == 0, run.err
    assert "rsk: warning: serving on 0.0.0.0, not loopback" in run.err


# --- case 3: a 2 GB answer ---------------------------------------------------------------------------

def _rss(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except (OSError, ValueError, IndexError):
                pass
    return out


def _serve(store: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    port_sock = socket.socket()
    port_sock.bind(("127.0.0.1", 0))
    port = port_sock.getsockname()[1]
    port_sock.close()
    proc = subprocess.Popen([str(RSK), "serve", str(store), "--port", str(port), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}/query"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read()
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.5):
            if (store / SERVE_FILE).exists():  # the note is written once the endpoint is up
                return proc, url
        time.sleep(0.1)
    raise AssertionError("rsk serve did not start")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads memory use from /proc")
def test_a_2_gb_answer_is_streamed_and_cut_with_memory_bounded(tmp_path):
    store = make_store(tmp_path / "s")
    proc, url = _serve(store, "--max-result-mb", "24", "--query-timeout", "60")
    try:
        product = "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i }"  # DEMO_QUADS^3 rows, far past 2 GB of JSON
        request = urllib.request.Request(url, data=urllib.parse.urlencode({"query": product}).encode(),
                                         headers={"Content-Type": "application/x-www-form-urlencoded"})
        got = 0
        with pytest.raises((urllib.error.URLError, ConnectionError, OSError, Exception)) as cut:
            with urllib.request.urlopen(request, timeout=120) as response:
                assert response.status == 200
                while chunk := response.read(1 << 20):
                    got += len(chunk)
                raise AssertionError(f"the answer ended after {got} bytes without being cut")
        assert "without being cut" not in str(cut.value)
        assert 16 << 20 < got <= (24 << 20) + (1 << 20)
        peak = _rss(proc.pid) + sum(_rss(child) for child in _children(proc.pid))
        assert peak < SERVE_CAP, f"rsk serve and Oxigraph peaked at {peak >> 20} MiB"
        assert count(url) == DEMO_QUADS  # it lives on, the store intact
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)


# --- case 4: the note, and a serve that dies -------------------------------------------------------

def test_a_forged_note_without_a_server_is_ignored(tmp_path, trap):
    store = make_store(tmp_path / "s")
    note = store / SERVE_FILE
    note.write_text(json.dumps({"pid": 1, "write_url": trap.url, "query_url": trap.url + "/query", "token": "x"}))
    os.chmod(note, 0o600)
    run = run_rsk("merge", HUMAN, "-o", store, memory=4 << 30)
    assert trap.hits == [], "nothing went to the URL the note named"
    assert run.code == 0, run.err
    run = run_rsk("sparql", store, COUNT, "--emit", "csv", memory=4 << 30)
    assert run.code == 0 and int(run.out.split()[-1]) > DEMO_QUADS
    assert trap.hits == []
    assert served_remote(store) is None


def test_a_forged_note_beside_a_live_server_gets_nothing(tmp_path, trap):
    store = make_store(tmp_path / "s")
    proc, url = _serve(store)
    try:
        note = store / SERVE_FILE
        real = json.loads(note.read_text())
        for forged in ({**real, "write_url": trap.url},  # the server's pid and token, another URL
                       {**real, "pid": 1, "write_url": trap.url},
                       {**real, "token": "guessed"}):  # the real URL, a token the server does not hold
            note.write_text(json.dumps(forged))
            os.chmod(note, 0o600)
            run = run_rsk("merge", HUMAN, "-o", store, memory=4 << 30)
            assert trap.hits == [], "nothing went to the URL the note named"
            assert run.code == 3 and run.one_line and "does not check out" in run.err
            with pytest.raises(StoreError, match="does not check out"):
                served_remote(store)
        assert count(url) == DEMO_QUADS
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="finds the Oxigraph child in /proc")
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_the_oxigraph_server_dies_with_rsk_serve(tmp_path, how):
    store = make_store(tmp_path / "s")
    proc, url = _serve(store)
    children = _children(proc.pid)
    assert children, "rsk serve runs Oxigraph as its child"
    write_url = json.loads((store / SERVE_FILE).read_text())["write_url"]
    proc.send_signal(how)
    proc.wait(timeout=60)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(c) for c in children):
        time.sleep(0.1)
    assert not any(_alive(c) for c in children), "no orphan server with the store's read-write port"
    with pytest.raises(OSError):
        urllib.request.urlopen(urllib.request.Request(write_url + "/update", data=b"update=DROP+ALL"), timeout=5)
    if how == signal.SIGTERM:
        assert not (store / SERVE_FILE).exists()
    proc, url = _serve(store)  # and it serves again, the store intact
    try:
        assert count(url) == DEMO_QUADS
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="finds the Oxigraph child in /proc")
def test_a_sigterm_the_moment_the_server_is_up_stops_it_whole(tmp_path):
    """Issue 18 audit: a SIGTERM that came after the note was written but before `rsk serve` entered
    the block that stops the server exited 143 with the note left behind (2 of 10 tries on a busy
    machine). It is now held while the server starts and delivered once the clean-up is in place."""
    store = make_store(tmp_path / "s")
    for delay in (0.0, 0.0, 0.0, 0.3, 0.6, 1.0):  # at the note, and while the server starts
        port_sock = socket.socket()
        port_sock.bind(("127.0.0.1", 0))
        port = port_sock.getsockname()[1]
        port_sock.close()
        proc = subprocess.Popen([str(RSK), "serve", str(store), "--port", str(port)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        started = time.monotonic()
        while not (store / SERVE_FILE).exists() and proc.poll() is None and time.monotonic() - started < max(delay, 60):
            if delay and time.monotonic() - started >= delay:
                break
            time.sleep(0.001)
        children = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        # -15: the signal came before Python had loaded the command (nothing started yet)
        assert proc.returncode in (0, 143) or (proc.returncode == -signal.SIGTERM and not children), err
        assert "Traceback" not in err, err
        assert not (store / SERVE_FILE).exists(), f"the note outlived the server (SIGTERM after {delay} s)"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(c) for c in children):
            time.sleep(0.1)
        assert not any(_alive(c) for c in children)


TGKILL = {"x86_64": 234, "aarch64": 131}.get(os.uname().machine)  # the syscall that signals one thread


@pytest.mark.skipif(TGKILL is None or not Path("/proc/self/task").exists(), reason="needs Linux's tgkill and /proc")
def test_a_sigterm_handed_to_a_listener_thread_stops_the_server(tmp_path):
    """The kernel hands a process-wide SIGTERM (or Ctrl-C) to any of its threads. One that lands on a
    listener thread only trips Python's flag; the main thread sat in a blocking waitpid() on the Oxigraph
    server and never ran the handler, so `rsk serve` ignored the SIGTERM for good (CI, 2026-12-18: 1 of 6
    tries timed out after 120 s). Sent here to a listener thread on purpose."""
    import ctypes

    store = make_store(tmp_path / "s")
    port_sock = socket.socket()
    port_sock.bind(("127.0.0.1", 0))
    port = port_sock.getsockname()[1]
    port_sock.close()
    proc = subprocess.Popen([str(RSK), "serve", str(store), "--port", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert "serving" in proc.stderr.readline()
        deadline = time.monotonic() + 30
        threads: list[int] = []
        while time.monotonic() < deadline and not threads:  # a thread that takes SIGTERM (none that block it)
            threads = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task")
                       if int(t) != proc.pid and not _blocks(proc.pid, int(t), signal.SIGTERM)]
            time.sleep(0.05)
        assert threads, "rsk serve runs its listeners on threads of their own"
        assert ctypes.CDLL(None, use_errno=True).syscall(TGKILL, proc.pid, threads[-1], signal.SIGTERM) == 0
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode in (0, 143), err
    assert "Traceback" not in err and not (store / SERVE_FILE).exists()


def _blocks(pid: int, tid: int, signum: int) -> bool:
    """Whether thread `tid` of `pid` blocks `signum` (a signal sent to it would wait there for good)."""
    with open(f"/proc/{pid}/task/{tid}/status") as f:
        mask = next(int(line.split()[1], 16) for line in f if line.startswith("SigBlk:"))
    return bool(mask >> (signum - 1) & 1)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# --- case 5: only a store is served ------------------------------------------------------------------

def test_a_folder_of_other_files_is_not_made_a_store(tmp_path):
    pictures = tmp_path / "pictures"
    pictures.mkdir()
    (pictures / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    run = run_rsk("serve", pictures, "--port", "0", "--duration", "0")
    assert run.code == 2 and run.one_line and "not a store" in run.err
    run = run_rsk("serve", pictures, "--port", "0", "--duration", "0", "--init")
    assert run.code == 2 and run.one_line
    assert sorted(p.name for p in pictures.iterdir()) == ["a.png"]


def test_a_new_store_needs_init(tmp_path):
    run = run_rsk("serve", tmp_path / "new", "--port", "0", "--duration", "0")
    assert run.code == 2 and run.one_line and "--init" in run.err
    assert not (tmp_path / "new").exists()
    run = run_rsk("serve", tmp_path / "new", "--port", "0", "--duration", "0", "--init")
    assert run.code == 0, run.err
    assert (tmp_path / "new" / "CURRENT").exists()
    assert not (tmp_path / "new" / SERVE_FILE).exists() and (tmp_path / "new" / LOCK_FILE).exists()
