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

import json
import os
from pathlib import Path
import pyoxigraph as ox

from rsk.errors import GraphLoadError, StoreError
from rsk.kb.graph.backends.memory import MemoryStore
from rsk.kb.graph.cliplog import ClipLog, Recovery, pending_segments
from rsk.kb.graph.store import Durability, Store
from rsk.kb.graph.timeindex import ClipSpan, TimeIndex, store_stamp

INDEX_CACHE = "rsk-time-index.bin"
SERVE_FILE = "rsk-serve.json"


def served_write_url(directory: Path) -> str | None:
    """The private write endpoint of a live `rsk serve` on this store directory, if there is one.

    The server then holds the store's only writer lock, so writers and readers go through it."""
    try:
        info = json.loads((Path(directory) / SERVE_FILE).read_text())
        os.kill(int(info["pid"]), 0)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return info.get("write_url")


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
    served = served_write_url(path) if path.is_dir() else None
    if served is not None:
        from rsk.kb.graph.backends.remote import open_remote

        return open_remote(served, read_only=read_only, durability=durability)
    if durability is None:
        durability = Durability.clip_log
    return EmbeddedStore(path, read_only=read_only, durability=Durability(durability))

