"""The clip log: durable appends to an on-disk store, bulk-loaded into RocksDB in the background.

    log = ClipLog(ox_store, directory); log.append(body); log.sync()

What `Durability.clip_log` means for a store directory (`rsk.kb.graph.backends.embedded`): each
clip's TriG body is appended whole, with an end mark, to a segment file in the store directory
with one `write()`, so once the call returns a killed process cannot lose the clip. Two background
threads bulk-load full segments into RocksDB and delete them; a store opened after a crash loads
what the log still holds (`ClipLog.recover`). RocksDB commits about 40,000 to 80,000 quads a
second here in transactions, and several times that in bulk loads from two threads.
"""
from __future__ import annotations

import os
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pyoxigraph as ox

from rsk.errors import RskNote, StoreError
from rsk.kb.cachefile import is_regular_file, read_bytes
from rsk.kb.safe_parse import max_bytes

LOG_PREFIX = "rsk-pending-"  # segment files inside the store directory (RocksDB ignores them)
LOG_SUFFIX = ".trig"
END_MARK = b"# rsk-end\n"  # closes every appended body: a TriG comment, so segments parse as they are


def _segment_number(path: Path) -> int:
    return int(path.name[len(LOG_PREFIX):-len(LOG_SUFFIX)])


def pending_segments(directory: Path) -> list[Path]:
    """The clip-log segments not yet loaded into the store at `directory`, oldest first."""
    try:
        found = [p for p in directory.iterdir() if p.name.startswith(LOG_PREFIX) and p.name.endswith(LOG_SUFFIX)]
    except OSError:
        return []
    return sorted((p for p in found if p.name[len(LOG_PREFIX):-len(LOG_SUFFIX)].isdigit()), key=_segment_number)


def _complete_part(data: bytes) -> bytes:
    """The bodies of a segment up to its last end mark: a torn tail (a killed write) is dropped."""
    cut = data.rfind(b"\n" + END_MARK)  # a mark starts a line: no literal holds a raw newline
    return data[: cut + 1 + len(END_MARK)] if cut >= 0 else b""


def _segment_bytes(path: Path) -> bytes:
    """A segment's bytes. A store folder can come from someone else, so only a regular file rsk could
    have written is read: a link (to a private file, which would be loaded or set aside into the
    store) or a file past the input limit is refused, and the store is not opened until it is removed."""
    if not is_regular_file(path):
        raise StoreError(f"{path}: not a regular file (a link?); a clip-log segment is a file rsk writes "
                         "itself: remove it, then open the store again")
    data = read_bytes(path, max_bytes())
    if data is None:
        raise StoreError(f"{path}: cannot be read, or is over the input limit (RSK_MAX_INPUT_BYTES); move it "
                         "out of the store folder to open the store")
    return data


def _append_only(path: Path):
    """`path` opened to append, created if missing, never through a link planted at its name."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        if os.path.islink(path):
            raise StoreError(f"{path}: is a link; rsk writes set-aside records only into a file of its own: "
                             "remove the link") from None
        raise
    return os.fdopen(fd, "ab")


@dataclass
class Recovery:
    """What opening a store found in its clip log: bodies of a killed run, loaded on open."""

    segments: int = 0
    bodies: int = 0
    torn_bytes: int = 0  # an incomplete last write, dropped
    set_aside: int = 0  # records of this open that did not parse (see `replay` below)
    rejected: list[str] = field(default_factory=list)  # every set-aside file in the store, reported on each open


class ClipLog:
    """Write-behind for one on-disk store: each body is appended whole (with an end mark) to a
    segment file in the store directory with one `write()`, which a killed process cannot undo;
    full segments are bulk-loaded into RocksDB by `workers` background threads (pyoxigraph
    releases the GIL), then deleted. `sync()` loads everything pending and waits: every query
    calls it first, so readers in this process see every clip appended before.

    A segment is handed to the loaders when it holds `batch` bodies, or `delay` seconds after
    its first body while a loader is idle, so a live camera's clips reach RocksDB (where `rsk
    serve` or the next open finds them) within about `delay` seconds, and a fast producer gets
    big batches. At
    most `workers + 1` segments wait in memory; a producer faster than the loaders then waits.
    A store reopened after a crash loads what the log still holds (`Recovery`): bodies are
    replayed whole or not at all, and replaying one already loaded changes nothing, because clip
    bodies hold IRIs and literals only (no blank nodes).

    Bodies are loaded with pyoxigraph's `lenient` parsing (syntax is checked, IRI and literal
    contents are not: about 10 % faster): they must come from rsk's own writers, as
    `DynamicGraph.add_clip`'s do (base IRI and tokens validated, literals escaped).
    """

    def __init__(self, store: ox.Store, directory: Path, *, batch: int = 8000, delay: float = 0.2,
                 workers: int = 2, min_piece: int = 1000):
        from concurrent.futures import ThreadPoolExecutor

        self.store, self.directory = store, directory
        self.batch, self.delay, self.workers, self.min_piece = batch, delay, workers, min_piece
        self._lock = threading.Condition()
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix="rsk-clip-log")
        self._inflight: dict[Path, int] = {}  # segments handed to the loaders -> pieces not yet loaded
        self._error: BaseException | None = None
        existing = pending_segments(directory)
        self._number = _segment_number(existing[-1]) + 1 if existing else 0
        self._fd: int | None = None
        self._parts: list[bytes] = []
        self._opened_at = 0.0
        self._closed = False
        self._timer = threading.Thread(target=self._tick, name="rsk-clip-log-timer", daemon=True)
        self._timer.start()

    # --- producer side -------------------------------------------------------------------

    def append(self, body: str) -> None:
        data = body.encode() + (END_MARK if body.endswith("\n") else b"\n" + END_MARK)
        with self._lock:
            self._raise_error()
            if self._fd is None:
                path = self._path(self._number)
                try:
                    self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW, 0o644)
                except OSError as exc:
                    raise StoreError(f"{self.directory}: cannot write the clip log ({exc.strerror})") from None
                self._opened_at = time.monotonic()
            offset = os.lseek(self._fd, 0, os.SEEK_END)
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(self._fd, view):]
            except OSError as exc:
                try:  # no half body left between whole ones (recovery keeps up to the last end mark)
                    os.ftruncate(self._fd, offset)
                except OSError:
                    pass
                raise StoreError(f"{self.directory}: clip log write failed ({exc.strerror}); "
                                 "every clip before this one is kept") from None
            self._parts.append(data)
            if len(self._parts) >= self.batch:
                while len(self._inflight) > self.workers and self._error is None:
                    self._lock.wait()  # back-pressure: bounded memory
                self._rotate()

    def sync(self) -> None:
        """Load every appended body into the store and wait for it."""
        with self._lock:
            self._rotate()
            while self._inflight and self._error is None:
                self._lock.wait()
            self._raise_error()

    def close(self) -> None:
        try:
            self.sync()
        finally:
            with self._lock:
                self._closed = True
                self._lock.notify_all()
            self._pool.shutdown(wait=True)
            self.store = None  # type: ignore[assignment]  # so the store's lock goes with its owner

    # --- internals ------------------------------------------------------------------------

    def _path(self, number: int) -> Path:
        return self.directory / f"{LOG_PREFIX}{number:08d}{LOG_SUFFIX}"

    def _raise_error(self) -> None:
        if self._error is not None:
            raise StoreError(f"{self.directory}: loading the clip log failed ({self._error}); the clips are "
                             f"kept in {LOG_PREFIX}*{LOG_SUFFIX} and load when the store is next opened")

    def _rotate(self) -> None:  # holds the lock
        if self._fd is None:
            return
        os.close(self._fd)
        path, parts = self._path(self._number), self._parts
        self._fd, self._parts = None, []
        self._number += 1
        # A segment is loaded in up to `workers` pieces at once (each piece whole bodies, none
        # under `min_piece`), so a lone segment, e.g. the last one before a query, uses every
        # loader; its file goes once every piece is in the store.
        step = -(-len(parts) // max(1, min(self.workers, len(parts) // self.min_piece)))
        pieces = [b"".join(parts[i:i + step]) for i in range(0, len(parts), step)]
        self._inflight[path] = len(pieces)
        for piece in pieces:
            self._pool.submit(self._load, path, piece)

    def _load(self, path: Path, data: bytes) -> None:
        try:
            self.store.bulk_load(data, ox.RdfFormat.TRIG, lenient=True)
        except BaseException as exc:  # kept for the producer; the segment file stays for recovery
            with self._lock:  # without its traceback, whose frames hold the segment's bytes
                self._error = self._error or exc.with_traceback(None)
        finally:
            with self._lock:
                self._inflight[path] -= 1
                if not self._inflight[path]:
                    del self._inflight[path]
                    if self._error is None:
                        path.unlink(missing_ok=True)
                self._lock.notify_all()

    def _tick(self) -> None:
        with self._lock:
            while not self._closed:
                self._lock.wait(self.delay / 2)
                if (self._fd is not None and sum(self._inflight.values()) < self.workers
                        and time.monotonic() - self._opened_at >= self.delay and self._error is None):
                    self._rotate()

    # --- recovery ------------------------------------------------------------------------

    @staticmethod
    def recover(store: ox.Store, directory: Path) -> Recovery:
        """Load what a killed writer left in the clip log, then delete it (idempotent)."""
        report = Recovery()
        for path in pending_segments(directory):
            data = _segment_bytes(path)
            part = _complete_part(data)
            report.torn_bytes += len(data) - len(part)
            try:
                if part:
                    ox.Store().bulk_load(part, ox.RdfFormat.TRIG, lenient=True)  # parses? nothing loaded yet
            except SyntaxError:  # record by record: every valid one loaded, the others set aside
                loaded, aside = replay(store, path, part, END_MARK)
                report.segments += 1
                report.bodies += loaded
                report.set_aside += aside
                path.unlink()
                continue
            if part:
                store.bulk_load(part, ox.RdfFormat.TRIG, lenient=True)
            report.segments += 1
            report.bodies += part.count(b"\n" + END_MARK)
            path.unlink()
        return report


# --- what a replay could not load: set aside, reported on every open, moved out by --repair -------
#
# A segment that does not parse whole is replayed record by record (`replay`): every record that
# parses is loaded (records hold no blank nodes, so replaying one already loaded changes nothing),
# and only the records that do not are written, with the error, to `rsk-set-aside-<segment>.trig`
# in the store folder. Each open of the store says so (an `RskNote`) until `rsk info STORE
# --repair` moves those records out of the store, into `<STORE>.set-aside.trig` beside it, where
# they can be read and fixed by hand.

SET_ASIDE_PREFIX = "rsk-set-aside-"
SET_ASIDE_SUFFIX = ".trig"
RECORD_MARK = b"# rsk-set-aside: "


@dataclass
class SetAside:
    """One file of records a store could not load: how many, and the first error."""

    path: Path
    records: int
    first_error: str

    def line(self) -> str:
        return f"{self.path.name}: {self.records} record(s) ({self.first_error})"


@dataclass
class RepairReport:
    moved_to: Path | None
    records: int
    files: list[str] = field(default_factory=list)


def split_records(data: bytes, end_mark: bytes) -> list[bytes]:
    """A segment's complete part as its records, each with its end mark."""
    sep = b"\n" + end_mark
    out, start = [], 0
    while (i := data.find(sep, start)) >= 0:
        out.append(data[start:i + len(sep)])
        start = i + len(sep)
    return out


def replay(store: ox.Store, segment: Path, part: bytes, end_mark: bytes) -> tuple[int, int]:
    """Load every record of a segment that did not parse whole; set the others aside.
    Returns (records loaded, records set aside)."""
    good: list[ox.Quad] = []
    bad: list[tuple[bytes, str]] = []
    loaded = 0
    for record in split_records(part, end_mark):
        try:
            quads = list(ox.parse(record, ox.RdfFormat.TRIG, lenient=True))
        except SyntaxError as exc:
            bad.append((record, str(exc).splitlines()[0][:200] if str(exc) else "syntax error"))
            continue
        good.extend(quads)
        loaded += 1
    if good:
        store.bulk_extend(good)
    if bad:
        aside = segment.with_name(SET_ASIDE_PREFIX + segment.name[len("rsk-pending-"):])
        with _append_only(aside) as f:
            for record, why in bad:
                f.write(RECORD_MARK + why.replace("\n", " ").encode() + b"\n" + record)
            f.flush()
            os.fsync(f.fileno())
    return loaded, len(bad)


def set_aside(directory: Path) -> list[SetAside]:
    """The set-aside files in a store folder (and the `.rejected` segments of older versions)."""
    found: list[SetAside] = []
    try:
        names = sorted(p for p in directory.iterdir()
                       if (p.name.startswith(SET_ASIDE_PREFIX) and p.name.endswith(SET_ASIDE_SUFFIX))
                       or p.name.endswith(".trig.rejected"))
    except OSError:
        return []
    for path in names:
        data = read_bytes(path, max_bytes())  # a link or a device planted in the folder is not ours
        if data is None:
            continue
        records = data.count(RECORD_MARK) or 1
        first = ""
        if data.startswith(RECORD_MARK):
            first = data[len(RECORD_MARK):data.find(b"\n")].decode("utf-8", "replace")
        found.append(SetAside(path, records, first or "did not parse"))
    return found


def note_set_aside(directory: Path) -> list[SetAside]:
    """Warn (RskNote) about every set-aside file; the CLI prints it on every open of the store."""
    found = set_aside(directory)
    if found:
        total = sum(s.records for s in found)
        warnings.warn(RskNote(
            f"{directory}: {total} clip-log record(s) could not be loaded and are set aside, not in the "
            f"store ({'; '.join(s.line() for s in found)}); read them, then `rsk info {directory} --repair` "
            f"moves them out"), stacklevel=3)
    return found


def repair(directory: Path) -> RepairReport:
    """Move every set-aside record out of the store folder, appended to `<store>.set-aside.trig`
    beside it (nothing is deleted); the store then opens without a note."""
    found = set_aside(directory)
    if not found:
        return RepairReport(None, 0)
    target = directory.parent / f"{directory.name}.set-aside.trig"
    try:
        with _append_only(target) as out:
            for s in found:
                out.write(f"# from {s.path.name}\n".encode())
                out.write(read_bytes(s.path, max_bytes()) or b"")
            out.flush()
            os.fsync(out.fileno())
    except OSError as exc:
        raise StoreError(f"{target}: cannot write the set-aside records there ({exc.strerror}); nothing was "
                         "moved") from None
    for s in found:
        s.path.unlink(missing_ok=True)
    return RepairReport(target, sum(s.records for s in found), [s.path.name for s in found])
