"""A read-only SPARQL 1.1 endpoint over an embedded store, while captioning goes on writing to it.

    with serve_store(Path("run.store"), port=7878) as server:   # http://127.0.0.1:7878/query
        server.wait()

The Oxigraph server (from the `oxigraph` PyPI package) opens the store read-write on a private
loopback port: an on-disk Oxigraph store has one writer at a time, and opening it read-only beside a
writer is undefined behaviour, so the server itself must be that writer. A small proxy on the public
address passes only SPARQL queries through, which makes the public endpoint read-only. A file
`<store>/rsk-serve.json` tells `rsk caption --store <store>` to write through the private port.
"""
from __future__ import annotations

import contextlib
import errno
import http.client
import http.server
import json
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from rsk.errors import StoreError, UsageError
from rsk.kb.graph.backends.embedded import SERVE_FILE, served_write_url
from rsk.kb.graph.cliplog import pending_segments
from rsk.kb.graph.store import open_store

__all__ = ["SERVE_FILE", "Server", "oxigraph_binary", "serve_store", "served_write_url", "start"]
QUERY_PATHS = ("/query", "/sparql")


def oxigraph_binary() -> str:
    """The `oxigraph` server program, beside this Python or on PATH."""
    beside = Path(sys.executable).with_name("oxigraph")
    if beside.exists():
        return str(beside)
    found = shutil.which("oxigraph")
    if found is None:
        raise StoreError("the Oxigraph server is not installed: run `pip install oxigraph`")
    return found


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class _ReadOnlyProxy(http.server.ThreadingHTTPServer):
    daemon_threads = True
    upstream: tuple[str, int]


class _ProxyHandler(http.server.BaseHTTPRequestHandler):
    server: _ReadOnlyProxy
    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass

    def _refuse(self, status: int, text: str) -> None:
        body = (text + "\n").encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _forward(self, body: bytes | None) -> None:
        path = urllib.parse.urlsplit(self.path).path
        if path not in QUERY_PATHS:
            self._refuse(403, "read-only endpoint: only SPARQL queries at /query are served")
            return
        content_type = self.headers.get("Content-Type", "")
        if body is not None and content_type.startswith("application/sparql-update"):
            self._refuse(403, "read-only endpoint: SPARQL updates are refused")
            return
        if body is not None and content_type.startswith("application/x-www-form-urlencoded"):
            if "update" in urllib.parse.parse_qs(body.decode("utf-8", "replace")):
                self._refuse(403, "read-only endpoint: SPARQL updates are refused")
                return
        upstream = http.client.HTTPConnection(*self.server.upstream, timeout=300)
        headers = {k: v for k, v in self.headers.items() if k.lower() not in ("host", "connection")}
        try:
            upstream.request(self.command, self.path.replace("/sparql", "/query", 1), body, headers)
            response = upstream.getresponse()
            payload = response.read()
        except OSError as exc:
            self._refuse(502, f"the store's server did not answer: {exc}")
            return
        finally:
            upstream.close()
        self.send_response(response.status)
        for key, value in response.getheaders():
            if key.lower() not in ("transfer-encoding", "connection", "content-length"):
                self.send_header(key, value)
        self.send_header("Content-Length", str(len(payload)))
        self.end_headers()
        self.wfile.write(payload)

    def do_GET(self):  # noqa: N802 - http.server's naming
        self._forward(None)

    def do_POST(self):  # noqa: N802
        length = int(self.headers.get("Content-Length") or 0)
        self._forward(self.rfile.read(length))

    def do_PUT(self):  # noqa: N802
        self._refuse(403, "read-only endpoint")

    do_DELETE = do_PUT
    do_PATCH = do_PUT


@dataclass
class Server:
    """A running endpoint: `query_url` for readers, `write_url` (loopback only) for rsk caption."""

    store: Path
    query_url: str
    write_url: str
    process: subprocess.Popen
    proxy: _ReadOnlyProxy

    def wait(self, seconds: float | None = None) -> int | None:
        """Block until the server exits, or `seconds` pass; its exit code, or None if still up."""
        try:
            return self.process.wait(seconds)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        self.proxy.shutdown()
        self.proxy.server_close()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        with contextlib.suppress(FileNotFoundError):
            (self.store / SERVE_FILE).unlink()


def _wait_ready(process: subprocess.Popen, port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            err = (process.stderr.read() if process.stderr else b"").decode(errors="replace").strip()
            last = err.splitlines()[-1] if err else f"exit code {process.returncode}"
            raise StoreError(f"the Oxigraph server stopped at start: {last}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.05)
    process.kill()
    raise StoreError(f"the Oxigraph server did not start within {timeout:.0f} s")


def start(store: Path, bind: str = "127.0.0.1", port: int = 7878, timeout: float = 30.0) -> Server:
    """Serve `store` read-only at http://bind:port/query; raises if the port or store is taken."""
    store = Path(store)
    if store.exists() and not store.is_dir():
        raise UsageError(f"{store}: not a store directory (a store is a folder made by rsk caption --store)")
    if served_write_url(store):
        raise StoreError(f"{store}: already served by another `rsk serve` (see {store / SERVE_FILE})")
    try:
        proxy = _ReadOnlyProxy((bind, port), _ProxyHandler)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise StoreError(f"{bind}:{port} is already in use: pick another with --port") from exc
        raise StoreError(f"cannot listen on {bind}:{port}: {exc.strerror}") from exc
    store.mkdir(parents=True, exist_ok=True)
    if pending_segments(store):  # a killed writer's clip log: load it before the server owns the store
        try:
            open_store(store).close()
        except StoreError:
            proxy.server_close()
            raise
    private = _free_port()
    process = subprocess.Popen(
        [oxigraph_binary(), "serve", "--location", str(store), "--bind", f"127.0.0.1:{private}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        _wait_ready(process, private, timeout)
    except StoreError:
        proxy.server_close()
        raise
    proxy.upstream = ("127.0.0.1", private)
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    host, real_port = proxy.server_address[:2]
    server = Server(
        store=store,
        query_url=f"http://{host}:{real_port}/query",
        write_url=f"http://127.0.0.1:{private}",
        process=process,
        proxy=proxy,
    )
    info = {"pid": process.pid, "write_url": server.write_url, "query_url": server.query_url}
    tmp = store / f".{SERVE_FILE}.tmp"
    tmp.write_text(json.dumps(info))
    tmp.replace(store / SERVE_FILE)
    return server


@contextlib.contextmanager
def serve_store(store: Path, bind: str = "127.0.0.1", port: int = 7878) -> Iterator[Server]:
    server = start(store, bind, port)
    try:
        yield server
    finally:
        server.stop()
