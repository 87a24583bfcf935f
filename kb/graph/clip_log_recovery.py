"""Replaying a killed writer's clip log record by record, and what it had to set aside.

    report = recover(ox_store, store_dir)      # on open: every valid record loaded
    set_aside(store_dir)                       # records kept aside, reported on every open
    repair(store_dir)                          # `rsk info STORE --repair`: move them out

A segment of the clip log (kb.graph.store.ClipLog) holds whole clip bodies, each closed by an end
mark. On open, a segment that parses is bulk-loaded as before. One that does not is replayed
record by record: every record that parses is loaded (records hold no blank nodes, so replaying
one already loaded changes nothing), and only the records that do not are written, with the
error, to `rsk-set-aside-<segment>.trig` in the store folder. Each open of the store says so
(an `RskNote`) until `rsk info STORE --repair` moves those records out of the store, into
`<STORE>.set-aside.trig` beside it, where they can be read and fixed by hand.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pyoxigraph as ox

from rsk.errors import RskNote, StoreError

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
        with open(aside, "ab") as f:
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
        try:
            data = path.read_bytes()
        except OSError:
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
        with open(target, "ab") as out:
            for s in found:
                out.write(f"# from {s.path.name}\n".encode())
                out.write(s.path.read_bytes())
            out.flush()
            os.fsync(out.fileno())
    except OSError as exc:
        raise StoreError(f"{target}: cannot write the set-aside records there ({exc.strerror}); nothing was "
                         "moved") from None
    for s in found:
        s.path.unlink(missing_ok=True)
    return RepairReport(target, sum(s.records for s in found), [s.path.name for s in found])
