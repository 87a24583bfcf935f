"""A read-only SPARQL 1.1 endpoint over an embedded store, while captioning goes on writing to it.

    with serve_store(Path("run.store"), port=7878) as server:   # http://127.0.0.1:7878/query
        server.wait()

An on-disk Oxigraph store has one writer at a time, and opening it read-only beside a writer is
undefined behaviour, so the Oxigraph server (the `oxigraph` PyPI package) owns the store, as a child
of this process, and two listeners of ours stand in front of it:

- the public endpoint (`query_url`) answers SPARQL queries only. Each query is checked before the
  server sees it (size, nesting, SERVICE: kb.graph.sparql_limits), requests are held to their
  Host and Origin (no DNS rebinding, no cross-site form POSTs) and to the SPARQL content types,
  the server stops a query at `timeout`, and the answer is streamed, cut at `max_result_bytes`;
- a private endpoint on 127.0.0.1 (`write_url`) passes everything, to a caller who presents the
  token of the note `<store>/rsk-serve.json` (mode 0600): `rsk caption --store`, `rsk merge`,
  `rsk sparql --allow-update` on the served store write through it.

The Oxigraph server listens on a random port of a random 127.x.y.z address that is written nowhere;
it cannot authenticate a caller (oxigraph 0.5 listens on TCP only, no Unix socket), so the address
is what keeps web pages from it. It runs in its own process group, gets SIGKILL when this process
dies (PR_SET_PDEATHSIG, Linux), and is stopped with it otherwise. While serving, this process holds
an exclusive lock on `<store>/rsk-serve.lock`; a client trusts the note only while that lock is
held, the note's pid owns the listening socket of `write_url`, and the endpoint proves it holds the
note's token (`served_remote`), before it sends anything else.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import hmac
import http.client
import http.server
import json
import os
import random
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from rsk.errors import QueryError, StoreError, UsageError
from rsk.kb.graph.backends.embedded import (
    HELLO_PATH,
    LOCK_FILE,
    SERVE_FILE,
    Served,
    is_loopback,
    note_proof,
    served_remote,
    served_write_url,
)
from rsk.kb.graph.cliplog import note_set_aside, pending_segments
from rsk.kb.graph.sparql_limits import check_query, check_timeout
from rsk.kb.graph.store import open_store

__all__ = ["LOCK_FILE", "SERVE_FILE", "Limits", "Served", "Server", "oxigraph_binary", "serve_store", "served_remote",
           "served_write_url", "start"]

QUERY_PATHS = ("/query", "/sparql")
SPARQL_QUERY = "application/sparql-query"
FORM = "application/x-www-form-urlencoded"
CHUNK = 64 * 1024
WAIT_SLICE = 0.2  # seconds the main thread waits on the Oxigraph server before it runs pending signal handlers
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


@dataclass(frozen=True)
class Limits:
    """What one request to the public endpoint may cost."""

    timeout: float = 60.0  # seconds a query may run (the Oxigraph server stops it)
    max_result_bytes: int = 256 << 20  # an answer is cut (the connection closed) past this
    max_request_bytes: int = 1 << 20  # a request body (the query) larger than this is refused: 413
    max_clients: int = 8  # requests answered at once; more get 503
    read_timeout: float = 30.0  # seconds a client may take to send its request


@dataclass
class Counters:
    """What the public endpoint refused or cut since it started (for `rsk serve`'s closing line)."""

    answered: int = 0
    refused: int = 0
    truncated: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def add(self, name: str) -> None:
        with self.lock:
            setattr(self, name, getattr(self, name) + 1)


def oxigraph_binary() -> str:
    """The `oxigraph` server program, beside this Python or on PATH."""
    beside = Path(sys.executable).with_name("oxigraph")
    if beside.exists():
        return str(beside)
    found = shutil.which("oxigraph")
    if found is None:
        raise StoreError("the Oxigraph server is not installed: run `pip install oxigraph`")
    return found


def _free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def _private_host() -> str:
    """A random loopback address on Linux (all of 127/8 is local there), else 127.0.0.1."""
    if sys.platform != "linux":
        return "127.0.0.1"
    rng = random.SystemRandom()
    for _ in range(8):
        host = f"127.{rng.randrange(1, 255)}.{rng.randrange(0, 256)}.{rng.randrange(1, 255)}"
        try:
            _free_port(host)
            return host
        except OSError:
            continue
    return "127.0.0.1"


# --- the listeners --------------------------------------------------------------------------------


class _Listener(http.server.ThreadingHTTPServer):
    daemon_threads = True
    request_queue_size = 64
    upstream: tuple[str, int]
    limits: Limits
    allow_service: bool
    allowed_hosts: frozenset[str] | None  # None: any Host (a public bind)
    counters: Counters
    token: str
    store_path: str

    def __init__(self, address, handler):
        host = address[0]
        self.address_family = socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET
        super().__init__((host.strip("[]"), address[1]), handler)
        self.limits = Limits()
        self.slots = threading.BoundedSemaphore(self.limits.max_clients)
        self.counters = Counters()


class _Handler(http.server.BaseHTTPRequestHandler):
    """What both listeners share: refusals, forwarding with a streamed, capped answer."""

    server: _Listener
    protocol_version = "HTTP/1.1"
    timeout = 30.0  # a client that does not send its request in time is dropped (slowloris)

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass

    def setup(self):
        self.timeout = self.server.limits.read_timeout
        super().setup()

    def _refuse(self, status: int, text: str, close: bool = False) -> None:
        body = (text + "\n").encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        if status == 503:
            self.send_header("Retry-After", "1")
        if close:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(body)
        self.server.counters.add("refused")

    def _body(self) -> bytes | None:
        """The request body within the size limit; None after refusing (the answer is sent)."""
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            self._refuse(411, "send the request with a Content-Length", close=True)
            return None
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            self._refuse(400, "Content-Length is not a number", close=True)
            return None
        if length < 0 or length > self.server.limits.max_request_bytes:
            self._refuse(413, f"request over {self.server.limits.max_request_bytes} bytes", close=True)
            return None
        return self.rfile.read(length) if length else b""

    def _forward(self, method: str, path: str, body: bytes | None, headers: dict[str, str], cap: int | None) -> None:
        limits = self.server.limits
        upstream = http.client.HTTPConnection(*self.server.upstream, timeout=limits.timeout + 10)
        try:
            upstream.request(method, path, body, headers)
            response = upstream.getresponse()
        except OSError as exc:
            upstream.close()
            self._refuse(502, f"the store's server did not answer: {exc}", close=True)
            return
        try:
            self.send_response(response.status)
            for key, value in response.getheaders():
                if key.lower() not in ("transfer-encoding", "connection", "content-length", "server"):
                    self.send_header(key, value)
            self.send_header("Transfer-Encoding", "chunked")
            self.end_headers()
            sent, deadline = 0, time.monotonic() + limits.timeout + 10
            while True:
                try:
                    chunk = response.read1(CHUNK) if hasattr(response, "read1") else response.read(CHUNK)
                except (OSError, http.client.HTTPException):
                    self.close_connection = True  # the server stopped mid-answer (its time-out)
                    break
                if not chunk:
                    self.wfile.write(b"0\r\n\r\n")
                    self.server.counters.add("answered")
                    break
                if (cap is not None and sent + len(chunk) > cap) or time.monotonic() > deadline:
                    # Cut: no final chunk, so a client sees an incomplete answer, never a short one.
                    self.close_connection = True
                    self.server.counters.add("truncated")
                    break
                self.wfile.write(b"%X\r\n%s\r\n" % (len(chunk), chunk))
                sent += len(chunk)
        except OSError:  # the client went away
            self.close_connection = True
        finally:
            upstream.close()  # the server sees the connection drop and stops the query


class _PublicHandler(_Handler):
    """Queries only, each checked; Host and Origin held to this endpoint; answers capped."""

    def _held(self) -> bool:
        """Refuse what a browser on another site, or a DNS-rebinding page, would send."""
        host = (self.headers.get("Host") or "").strip().lower()
        allowed = self.server.allowed_hosts
        if allowed is not None and host not in allowed:
            self._refuse(403, f"Host {host or '(none)'!r} is not this endpoint; use http://{sorted(allowed)[0]}/query",
                         close=True)
            return False
        origin = self.headers.get("Origin")
        if origin is not None and origin.rstrip("/").lower() != f"http://{host}":
            self._refuse(403, f"cross-origin request from {origin!r} refused", close=True)
            return False
        if self.headers.get("Sec-Fetch-Site", "none").lower() not in ("none", "same-origin"):
            self._refuse(403, "cross-site request refused", close=True)
            return False
        return True

    def _serve(self, method: str) -> None:
        if not self._held():
            return
        if not self.server.slots.acquire(blocking=False):
            self._refuse(503, "busy: too many queries at once; try again")
            return
        try:
            self._query(method)
        finally:
            self.server.slots.release()

    def _query(self, method: str) -> None:
        parts = urllib.parse.urlsplit(self.path)
        if parts.path not in QUERY_PATHS:
            self._refuse(403 if parts.path in ("/update", "/store") else 404,
                         "read-only endpoint: only SPARQL queries at /query are served")
            return
        params = urllib.parse.parse_qs(parts.query, keep_blank_values=True)
        if method == "POST":
            body = self._body()
            if body is None:
                return
            content_type = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
            if content_type == SPARQL_QUERY:
                try:
                    params["query"] = [body.decode("utf-8")]
                except UnicodeDecodeError:
                    self._refuse(400, "the query is not UTF-8 text")
                    return
            elif content_type == FORM:
                try:
                    form = urllib.parse.parse_qs(body.decode("ascii"), keep_blank_values=True, strict_parsing=False)
                except UnicodeDecodeError:
                    self._refuse(400, "the form is not URL-encoded text")
                    return
                for key, values in form.items():
                    params.setdefault(key, []).extend(values)
            elif content_type == "application/sparql-update":
                self._refuse(403, "read-only endpoint: SPARQL updates are refused")
                return
            else:
                self._refuse(415, f"POST a query as {SPARQL_QUERY} or {FORM}, not {content_type or '(none)'}")
                return
        if "update" in params:
            self._refuse(403, "read-only endpoint: SPARQL updates are refused")
            return
        queries = params.get("query", [])
        if len(queries) != 1:
            self._refuse(400, "give exactly one query (the `query` parameter)")
            return
        text = queries[0]
        from rsk.kb.graph.sources import is_update

        try:
            check_query(text, allow_service=self.server.allow_service, flag="rsk serve --allow-service")
        except QueryError as exc:
            self._refuse(400, str(exc))
            return
        if is_update(text):
            self._refuse(403, "read-only endpoint: SPARQL updates are refused")
            return
        form = [("query", text)] + [(k, v) for k in ("default-graph-uri", "named-graph-uri") for v in params.get(k, [])]
        headers = {"Content-Type": FORM, "Accept": (self.headers.get("Accept") or "*/*")[:512]}
        self._forward("POST", "/query", urllib.parse.urlencode(form).encode(), headers,
                      self.server.limits.max_result_bytes)

    def do_GET(self):  # noqa: N802 - http.server's naming
        self._serve("GET")

    def do_POST(self):  # noqa: N802
        self._serve("POST")

    def _read_only(self):
        self._refuse(405, "read-only endpoint: GET or POST SPARQL queries at /query", close=True)

    do_PUT = do_DELETE = do_PATCH = do_HEAD = do_OPTIONS = _read_only


class _PrivateHandler(_Handler):
    """Everything, for the holder of the token (rsk's own writers on this machine)."""

    def _authorised(self) -> bool:
        given = self.headers.get("Authorization", "")
        if not hmac.compare_digest(given.encode(), f"Bearer {self.server.token}".encode()):
            self._refuse(401, "this endpoint needs the token of the store's rsk-serve.json", close=True)
            return False
        host = (self.headers.get("Host") or "").split(":")[0]
        if not is_loopback(host) or self.headers.get("Origin") is not None:
            self._refuse(403, "local writers only", close=True)
            return False
        return True

    def _pass(self, method: str) -> None:
        parts = urllib.parse.urlsplit(self.path)
        if method == "GET" and parts.path == HELLO_PATH:
            nonce = urllib.parse.parse_qs(parts.query).get("nonce", [""])[0][:128]
            body = json.dumps({"proof": note_proof(self.server.token, nonce), "pid": os.getpid(),
                               "store": self.server.store_path}).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
            return
        if not self._authorised():
            return
        body = self._body() if method in ("POST", "PUT") else None
        if body is None and method in ("POST", "PUT"):
            return
        headers = {k: v for k, v in self.headers.items()
                   if k.lower() in ("content-type", "accept")}
        self._forward(method, self.path, body, headers, None)

    def do_GET(self):  # noqa: N802
        self._pass("GET")

    def do_POST(self):  # noqa: N802
        self._pass("POST")

    def do_PUT(self):  # noqa: N802
        self._pass("PUT")

    def do_DELETE(self):  # noqa: N802
        self._pass("DELETE")


# --- the server -----------------------------------------------------------------------------------


@dataclass
class Server:
    """A running endpoint: `query_url` for readers, `write_url` (loopback, token) for rsk's writers."""

    store: Path
    query_url: str
    write_url: str
    process: subprocess.Popen
    proxy: _Listener
    private: _Listener
    token: str
    lock_fd: int
    log: object
    counters: Counters
    serving: list = field(default_factory=list)  # the listeners whose serve_forever thread started

    @property
    def headers(self) -> dict[str, str]:
        """What a writer sends with each request to `write_url`."""
        return {"Authorization": f"Bearer {self.token}"}

    def wait(self, seconds: float | None = None) -> int | None:
        """Block until the Oxigraph server exits, or `seconds` pass; its exit code, or None if up.

        Waits in slices of WAIT_SLICE seconds: the kernel hands a SIGTERM or Ctrl-C to any thread of the
        process, and one handed to a listener thread only trips Python's flag, while a main thread blocked
        in waitpid() never returns to run the handler (`rsk serve` then ignored SIGTERM for good)."""
        deadline = None if seconds is None else time.monotonic() + seconds
        while True:
            left = WAIT_SLICE if deadline is None else min(WAIT_SLICE, deadline - time.monotonic())
            try:
                return self.process.wait(max(0.0, left))
            except subprocess.TimeoutExpired:
                if deadline is not None and time.monotonic() >= deadline:
                    return None

    def stopped_because(self) -> str:
        """Why the Oxigraph server stopped by itself: its exit code or signal and last line."""
        code = self.process.returncode
        how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        return f"{how}: {_last_line(self.log)}" if _last_line(self.log) else how

    def stop(self) -> None:
        for listener in (self.proxy, self.private):
            if listener in self.serving:  # shutdown() waits for a serve_forever that never started
                listener.shutdown()
            listener.server_close()
        _stop_process(self.process)
        with contextlib.suppress(FileNotFoundError):
            (self.store / SERVE_FILE).unlink()
        with contextlib.suppress(OSError):
            os.close(self.lock_fd)  # releases the serve lock
        with contextlib.suppress(Exception):
            self.log.close()


def _stop_process(process: subprocess.Popen) -> None:
    if process.poll() is None:
        with contextlib.suppress(OSError):
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(OSError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def _last_line(log) -> str:
    try:
        log.seek(0)
        lines = [line for line in log.read().decode(errors="replace").splitlines() if line.strip()]
    except (OSError, ValueError):
        return ""
    return lines[-1][:300] if lines else ""


def _die_with_parent(parent: int):
    """preexec_fn of the Oxigraph server: SIGKILL when rsk serve dies, however it dies."""
    def run() -> None:
        if sys.platform == "linux":
            with contextlib.suppress(Exception):
                libc = ctypes.CDLL(None, use_errno=True)
                libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)
    return run


def _wait_ready(process: subprocess.Popen, host: str, port: int, timeout: float, log) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            last = _last_line(log) or f"exit code {process.returncode}"
            raise StoreError(f"the Oxigraph server stopped at start: {last}")
        with contextlib.suppress(OSError), socket.create_connection((host, port), 0.2):
            return
        time.sleep(0.05)
    _stop_process(process)
    raise StoreError(f"the Oxigraph server did not start within {timeout:.0f} s")


def check_store_folder(store: Path, init: bool) -> None:
    """`rsk serve` serves a store; it makes one only with --init, and only in a new or empty folder."""
    if store.exists() and not store.is_dir():
        raise UsageError(f"{store}: not a store directory (a store is a folder made by rsk caption --store)")
    if store.is_dir() and (store / "CURRENT").exists():
        return
    if store.is_dir() and any(store.iterdir()):
        raise UsageError(f"{store}: a folder of other files, not a store (no RocksDB CURRENT file); "
                         "serve a store made by `rsk caption --store` or `rsk merge`")
    if not init:
        raise UsageError(f"{store}: no store there; make one with `rsk merge {store} FILE`, or pass --init "
                         "to serve a new, empty store")


def start(
    store: Path,
    bind: str = "127.0.0.1",
    port: int = 7878,
    timeout: float = 30.0,
    *,
    init: bool = False,
    public: bool = False,
    allow_service: bool = False,
    limits: Limits | None = None,
) -> Server:
    """Serve `store` read-only at http://bind:port/query; raises if the port or store is taken.

    A bind address other than loopback needs `public=True` (anyone who reaches the machine can
    then query the store, never write to it)."""
    store = Path(store)
    limits = limits or Limits()
    check_timeout(limits.timeout, "--query-timeout")
    if not 0 <= port <= 65535:
        raise UsageError(f"--port {port}: must be 0-65535")
    loopback = is_loopback(bind)
    if not loopback and not public:
        raise UsageError(f"--bind {bind}: not a loopback address, so anyone who reaches this machine could "
                         "query the store; add --public if that is what you want")
    check_store_folder(store, init)
    store.mkdir(parents=True, exist_ok=True)
    lock_fd = _take_lock(store)
    try:
        return _start_locked(store, bind, port, timeout, loopback, allow_service, limits, lock_fd)
    except BaseException:
        os.close(lock_fd)
        raise


def _take_lock(store: Path) -> int:
    import fcntl

    fd = os.open(store / LOCK_FILE, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise StoreError(f"{store}: already served by another `rsk serve` (it holds {store / LOCK_FILE})") from None
    return fd


def _start_locked(store, bind, port, timeout, loopback, allow_service, limits, lock_fd) -> Server:
    try:
        proxy = _Listener((bind, port), _PublicHandler)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise StoreError(f"{bind}:{port} is already in use: pick another with --port") from exc
        raise StoreError(f"cannot listen on {bind}:{port}: {exc.strerror}") from exc
    cleanup: list = [proxy.server_close]
    try:
        private = _Listener(("127.0.0.1", 0), _PrivateHandler)
        cleanup.append(private.server_close)
        with contextlib.suppress(FileNotFoundError):
            (store / SERVE_FILE).unlink()  # we hold the serve lock: any note there is a dead server's
        if pending_segments(store):  # a killed writer's clip log: load it before the server owns the store
            open_store(store).close()
        else:
            note_set_aside(store)  # records a killed writer's log could not load: said on every open
        host = _private_host()
        inner_port = _free_port(host)
        log = tempfile.TemporaryFile()
        cleanup.append(log.close)
        process = subprocess.Popen(
            [oxigraph_binary(), "serve", "--location", str(store), "--bind", f"{host}:{inner_port}",
             "--timeout-s", str(max(1, int(limits.timeout + 0.999)))],
            stdin=subprocess.DEVNULL, stdout=log, stderr=log,
            start_new_session=True, preexec_fn=_die_with_parent(os.getpid()),
        )
        _wait_ready(process, host, inner_port, timeout, log)
    except BaseException:
        for close in reversed(cleanup):
            close()
        raise
    token = secrets.token_urlsafe(32)
    real_host, real_port = proxy.server_address[:2]
    shown = f"[{real_host}]" if ":" in real_host else real_host
    counters = Counters()
    for listener in (proxy, private):
        listener.upstream = (host, inner_port)
        listener.limits = limits
        listener.allow_service = allow_service
        listener.counters = counters
        listener.token = token
        listener.store_path = str(store.resolve())
        listener.slots = threading.BoundedSemaphore(limits.max_clients)
    names = (LOOPBACK_NAMES + (shown,)) if loopback else None
    proxy.allowed_hosts = None if names is None else frozenset(
        [f"{n}:{real_port}" for n in names] + ([*names] if real_port == 80 else []))
    private.allowed_hosts = None
    server = Server(store=store, query_url=f"http://{shown}:{real_port}/query",
                    write_url=f"http://127.0.0.1:{private.server_address[1]}", process=process,
                    proxy=proxy, private=private, token=token, lock_fd=lock_fd, log=log, counters=counters)
    try:  # from here on a failure or a Ctrl-C stops the whole server: no note left behind, no child
        for listener in (proxy, private):
            threading.Thread(target=listener.serve_forever, name="rsk-serve", daemon=True).start()
            server.serving.append(listener)
        note = {"pid": os.getpid(), "write_url": server.write_url, "query_url": server.query_url, "token": token}
        tmp = store / f".{SERVE_FILE}.tmp"
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(note))
        tmp.replace(store / SERVE_FILE)
    except BaseException:
        server.stop()
        raise
    return server


@contextlib.contextmanager
def serve_store(store: Path, bind: str = "127.0.0.1", port: int = 7878, **options) -> Iterator[Server]:
    server = start(store, bind, port, **options)
    try:
        yield server
    finally:
        server.stop()
