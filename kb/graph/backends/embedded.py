"""The embedded store backend: an Oxigraph (RocksDB) store directory on disk, one writer at a time.

    store = open_store("build/run.oxigraph")                                  # clip log
    store = open_store("build/run.oxigraph", durability="transaction")        # one per clip

What a store directory holds besides RocksDB's files (which RocksDB ignores): the clip log's
segments (`rsk-pending-*.trig`, see `rsk.kb.graph.cliplog`), the time index cache
(`rsk-time-index.bin`, valid while the data files are unchanged) and, while `rsk serve` holds the
store, `rsk-serve.json` with its private write endpoint, through which `open_store` then writes.

Opening a store loads what a killed writer left in its clip log (`store.recovery`); a read-only
open does that too when no writer holds the store.
"""
from __future__ import annotations

import contextlib
import hashlib
import hmac
import ipaddress
import json
import os
import secrets
import socket
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pyoxigraph as ox

from rsk.errors import GraphLoadError, StoreError
from rsk.kb.graph.backends.memory import MemoryStore
from rsk.kb.graph.cliplog import ClipLog, Recovery, note_set_aside, pending_segments
from rsk.kb.graph.store import Durability, Store
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex, store_stamp

INDEX_CACHE = "rsk-time-index.bin"
SERVE_FILE = "rsk-serve.json"  # while `rsk serve` holds the store: its private endpoint and token (0600)
LOCK_FILE = "rsk-serve.lock"  # held (flock) by `rsk serve` while it serves
HELLO_PATH = "/rsk/hello"  # where the private endpoint proves it holds the token


def is_loopback(host: str) -> bool:
    """Whether `host` (a name or an address) is this machine's loopback only."""
    name = host.strip("[]")
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(name, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(info[4][0]).is_loopback for info in infos)


# --- a served store: the note, and how a writer checks that it is true ----------------------------


@dataclass(frozen=True)
class Served:
    """A live `rsk serve` of a store, checked: where to send queries and writes, and how."""

    url: str
    headers: dict[str, str]
    pid: int


def served_remote(store: Path) -> Served | None:
    """The private endpoint of the `rsk serve` holding this store, checked; None if none is.

    None when the store is not being served (no note, or the serve lock is free: a stale or
    copied note is ignored, so the store opens as usual). StoreError when a server holds the store
    but its note does not check out (pid, socket, token), so a forged note never gets a byte."""
    store = Path(store)
    note_file = store / SERVE_FILE
    if not note_file.exists() or not _lock_held(store / LOCK_FILE):
        return None
    try:
        stat = note_file.lstat()
        note = json.loads(note_file.read_text())
        pid, url, token = int(note["pid"]), str(note["write_url"]), str(note["token"])
    except (OSError, ValueError, KeyError, TypeError):
        raise StoreError(f"{note_file}: a server holds {store} but its note cannot be read; stop that "
                         "`rsk serve`, or remove the note if none runs") from None
    why = _note_problem(stat, pid, url)
    if why is None:
        why = _hello_problem(url, token, store)
    if why is not None:
        raise StoreError(f"{note_file}: does not check out ({why}); nothing was sent. Stop the "
                         f"`rsk serve` of {store}, or remove the note if it is not yours")
    return Served(url, {"Authorization": f"Bearer {token}"}, pid)


def served_write_url(store: Path) -> str | None:
    """The private write endpoint of a live, checked `rsk serve` on this store, if there is one."""
    served = served_remote(store)
    return served.url if served is not None else None


def _lock_held(lock_file: Path) -> bool:
    import fcntl

    try:
        fd = os.open(lock_file, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing drops a lock we took
    return False


def _note_problem(stat: os.stat_result, pid: int, url: str) -> str | None:
    import stat as stat_mod

    if not stat_mod.S_ISREG(stat.st_mode):
        return "not a regular file"
    if hasattr(os, "getuid") and stat.st_uid != os.getuid():
        return "written by another user"
    if stat.st_mode & 0o077:
        return "readable or writable by others (a note rsk writes is mode 0600)"
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "http" or not parts.hostname or not is_loopback(parts.hostname) or not parts.port:
        return f"write_url {url!r} is not an http URL on this machine's loopback"
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return f"no process {pid}"
    except PermissionError:
        return f"process {pid} is not yours"
    if Path("/proc/net/tcp").exists() and not _listens(pid, parts.hostname, parts.port):
        return f"process {pid} does not listen on {parts.hostname}:{parts.port}"
    return None


def _listens(pid: int, host: str, port: int) -> bool:
    """Whether process `pid` holds the socket listening on host:port (Linux /proc)."""
    inodes = set()
    try:
        packed = socket.inet_aton(socket.gethostbyname(host))
    except OSError:
        return False
    want = f"{int.from_bytes(packed, 'little'):08X}:{port:04X}"
    with contextlib.suppress(OSError), open("/proc/net/tcp") as table:
        for line in table.readlines()[1:]:
            cols = line.split()
            if len(cols) > 9 and cols[1] == want and cols[3] == "0A":  # 0A: LISTEN
                inodes.add(f"socket:[{cols[9]}]")
    if not inodes:
        return False
    try:
        return any(os.readlink(f"/proc/{pid}/fd/{fd}") in inodes for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return False


def note_proof(token: str, nonce: str) -> str:
    return hmac.new(token.encode(), nonce.encode(), hashlib.sha256).hexdigest()


def _hello_problem(url: str, token: str, store: Path) -> str | None:
    """Ask the endpoint to prove it holds the token (an HMAC of a fresh nonce), and which store it
    serves; the token itself is not sent."""
    nonce = secrets.token_hex(16)
    try:
        with urllib.request.urlopen(f"{url.rstrip('/')}{HELLO_PATH}?nonce={nonce}", timeout=5) as resp:
            answer = json.loads(resp.read(4096))
    except (OSError, ValueError) as exc:
        return f"the endpoint did not answer rsk's check ({type(exc).__name__})"
    if not isinstance(answer, dict) or not hmac.compare_digest(str(answer.get("proof", "")), note_proof(token, nonce)):
        return "the endpoint does not hold the note's token"
    if str(answer.get("store")) != str(store.resolve()):
        return f"the endpoint serves {answer.get('store')}, not {store.resolve()}"
    return None




class EmbeddedStore(MemoryStore):
    """A pyoxigraph store on disk at `path` (RocksDB; one writer per directory).

    With `Durability.clip_log` (the default for writing), `append_clip` goes through the store's
    `ClipLog` (write-behind, crash-safe); with `Durability.transaction`, each clip is one RocksDB
    transaction. `write` is always one transaction.
    """

    persistent = True

    def __init__(self, path: str | Path, read_only: bool = False, *,
                 durability: Durability = Durability.clip_log):
        self.path = Path(path)
        self.log: ClipLog | None = None
        self.recovery: Recovery | None = None
        if self.path.exists() and not self.path.is_dir():
            raise StoreError(f"{path}: is a file, not a store directory (give a directory path)")
        if self.path.is_dir() and any(self.path.iterdir()) and not (self.path / "CURRENT").exists():
            error = GraphLoadError if read_only else StoreError
            raise error(
                f"{path}: not an rsk/Oxigraph store (no RocksDB CURRENT file); "
                "give an empty or new directory, or an existing store"
            )
        if read_only and not (self.path / "CURRENT").exists():
            raise GraphLoadError(f"{path}: no such file or store directory "
                                 f"(create a store with `rsk merge FILE -o {path}`)")
        self._read_only = read_only
        super().__init__(read_only=read_only, location=str(path))
        self.durability = Durability.transaction if read_only else durability
        if not read_only:
            self.recovery = ClipLog.recover(self._ox, self.path)
            if self.durability is Durability.clip_log:
                self.log = ClipLog(self._ox, self.path)
        self._note_set_aside()

    @property
    def recovered_clips(self) -> int:
        return self.recovery.bodies if self.recovery is not None else 0

    def _note_set_aside(self) -> None:
        """Every open of a store with set-aside clip-log records says so, until they are moved out."""
        found = note_set_aside(self.path)
        if found:
            self.recovery = self.recovery or Recovery()
            self.recovery.rejected = [s.line() for s in found]

    def _open(self) -> ox.Store:
        if self._read_only and pending_segments(self.path):
            self._recover_unlocked()
        try:
            return ox.Store.read_only(str(self.path)) if self._read_only else ox.Store(str(self.path))
        except OSError as exc:
            raise self._open_error(exc) from None

    def _open_error(self, exc: OSError) -> StoreError:
        text = str(exc)
        if "lock" in text.lower():
            return StoreError(
                f"{self.path}: store is locked by another process (an `rsk caption` writing to it?); "
                "stop it, or read the store with `rsk sparql`/`rsk serve`, which open it read-only"
            )
        return StoreError(f"{self.path}: cannot open store ({text.splitlines()[0]})")

    def _recover_unlocked(self) -> None:
        """A read-only open of a store whose writer was killed: load its clip log first, when no
        other process holds the store (a live writer loads its own log)."""
        try:
            writer = ox.Store(str(self.path))
        except OSError as exc:
            if "lock" in str(exc).lower():
                return
            raise self._open_error(exc) from None
        try:
            self.recovery = ClipLog.recover(writer, self.path)
            writer.flush()
        finally:
            del writer  # releases the RocksDB lock

    def _sync(self) -> None:
        if self.log is not None:
            self.log.sync()

    def sync(self) -> None:
        """Everything appended through the clip log is in RocksDB once this returns."""
        self._sync()

    def optimize(self) -> None:
        """Compact the RocksDB files (what a store that is only read from afterwards gains by)."""
        self._sync()
        self._ox.optimize()

    def append_clip(self, body: str, span: ClipSpan) -> None:
        """One clip's TriG body, durable once this returns: appended to the clip log, or one
        transaction (Durability.transaction)."""
        if self.log is None:
            self.write(body, clips=(span,))
            return
        self._refuse("write")
        self.log.append(body)
        self._took((span,))

    def _build_index(self) -> TimeIndex:
        """From the cache file when the store's data files are as it was written for; else one
        scan, saved for the next cold reader of a finished run."""
        self._sync()
        stamp = store_stamp(self.path)
        cache = self.path / INDEX_CACHE
        index = TimeIndex.load(cache, stamp) if stamp is not None else None
        if index is None:
            index = super()._build_index()
            if stamp is not None and stamp == store_stamp(self.path):
                try:
                    index.save(cache, stamp)
                except OSError:  # a read-only directory: just no cache
                    pass
        return index

    def close(self) -> None:
        if self._ox is None:
            return
        try:
            if self.log is not None:
                log, self.log = self.log, None
                log.close()  # raises StoreError if a load failed: its segment stays for the next open
        finally:
            if self.writable:
                try:
                    self._ox.flush()
                except OSError:
                    pass
            self._ox = None  # type: ignore[assignment]  # releases the RocksDB lock once collected


def open_directory(spec: str, *, read_only: bool = False, durability: Durability | None = None) -> Store:
    """A store directory: written through a live `rsk serve` when one holds it, else opened here
    (created if new, unless read-only)."""
    path = Path(spec)
    served = served_remote(path) if path.is_dir() else None
    if served is not None:
        from rsk.kb.graph.backends.remote import open_remote

        return open_remote(served.url, read_only=read_only, durability=durability, headers=served.headers)
    if durability is None:
        durability = Durability.clip_log
    return EmbeddedStore(path, read_only=read_only, durability=Durability(durability))

