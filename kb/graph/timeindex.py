"""The time index: clip intervals sorted by start, so a window finds its clip graphs by bisection.

    index = store.index; query = bind_graphs(query, index.between(3, 5))

FILTER on time is a full scan in every SPARQL engine. Instead `rsk sparql --between A B` asks the
index for the clips in range and injects them as `VALUES ?g { ... }` at the head of the query's
WHERE clause: the query names the clip graphs through `GRAPH ?g { ... }` (or `?event
rs:observedIn ?g` in a flattened file), and its cost grows with the window, not with the stream.
Each store owns its index (`Store.index`), built with one scan per store object; `save`/`load`
keep it in a file beside the data of a store directory, valid while `store_stamp` (the store's
data files) is unchanged.
"""
from __future__ import annotations

import bisect
import json
import math
import re
from array import array
from dataclasses import dataclass
from pathlib import Path

from rsk.errors import UsageError
from rsk.kb.cachefile import is_iri, read_bytes, write_atomic
from rsk.kb.rdf import RS_NS

INDEX_QUERY = f"""SELECT ?clip ?start ?end WHERE {{
  ?clip a <{RS_NS}Clip> ; <{RS_NS}startSeconds> ?start ; <{RS_NS}endSeconds> ?end .
}}"""
_MAGIC = b"RSK-TIME-INDEX 1\n"


def store_stamp(directory: Path) -> str | None:
    """What identifies the content of a RocksDB store directory: names, sizes and mtimes of its
    data files (SST, WAL, MANIFEST, CURRENT; not the info LOG a read-only open rewrites)."""
    parts = []
    try:
        for entry in sorted(directory.iterdir()):
            name = entry.name
            if name.endswith((".sst", ".log")) or name.startswith(("MANIFEST-", "CURRENT")):
                st = entry.stat()
                parts.append(f"{name}:{st.st_size}:{st.st_mtime_ns}")
    except OSError:
        return None
    return "|".join(parts)


@dataclass(frozen=True)
class ClipSpan:
    clip: str
    start: float
    end: float


class TimeIndex:
    """Clip intervals (start, end, clip IRI) sorted by start; windows are found by bisection.

    A clip is *in* the window [a, b] when its interval meets it (start <= b and end >= a); it
    is *at* t when start <= t <= end. Candidates lie between bisect(start >= a - longest clip)
    and bisect(start > b), so a lookup costs O(log n + clips in the window).
    """

    def __init__(self, spans: list[ClipSpan] | None = None):
        spans = sorted(spans or [], key=lambda s: (s.start, s.end, s.clip))
        self.starts = [s.start for s in spans]
        self.ends = [s.end for s in spans]
        self.clips = [s.clip for s in spans]
        self.longest = max((s.end - s.start for s in spans), default=0.0)

    QUERY = INDEX_QUERY  # ?clip ?start ?end of every clip

    @classmethod
    def from_rows(cls, rows) -> "TimeIndex":
        """From (clip, start, end) rows, e.g. the answer to `TimeIndex.QUERY`."""
        return cls([ClipSpan(str(c), float(str(s)), float(str(e))) for c, s, e in rows])

    def __len__(self) -> int:
        return len(self.clips)

    # --- a cache file beside an on-disk store, so a cold reader skips the O(clips) scan -------

    def save(self, path: Path, stamp: str) -> None:
        """Write the index to `path` (atomically, never through a link), tagged with the store's `stamp`."""
        header = json.dumps({"stamp": stamp, "n": len(self.clips), "longest": self.longest})
        write_atomic(path, b"".join([_MAGIC, header.encode(), b"\n", array("d", self.starts).tobytes(),
                                     array("d", self.ends).tobytes(), "\n".join(self.clips).encode()]))

    @classmethod
    def load(cls, path: Path, stamp: str) -> "TimeIndex | None":
        """The cached index, or None when the file is missing, damaged, forged or of another stamp:
        the store folder may come from someone else, so every number must be finite and in order and
        every clip an IRI (it is written into queries as <clip>)."""
        data = read_bytes(path)
        if data is None or not data.startswith(_MAGIC):
            return None
        end = data.find(b"\n", len(_MAGIC))
        header = None
        if end > 0:
            try:
                header = json.loads(data[len(_MAGIC):end])
            except (ValueError, RecursionError):
                return None
        if not isinstance(header, dict) or header.get("stamp") != stamp:
            return None
        n, pos = header.get("n"), end + 1
        if not isinstance(n, int) or isinstance(n, bool) or n < 0 or len(data) < pos + 16 * n:
            return None
        starts, ends = array("d"), array("d")
        starts.frombytes(data[pos:pos + 8 * n])
        ends.frombytes(data[pos + 8 * n:pos + 16 * n])
        try:
            clips = data[pos + 16 * n:].decode().split("\n") if n else []
        except UnicodeDecodeError:
            return None
        if len(clips) != n or not all(map(is_iri, clips)):
            return None
        starts_, ends_ = starts.tolist(), ends.tolist()
        if not all(map(math.isfinite, starts_)) or not all(map(math.isfinite, ends_)):
            return None
        if any(b < a for a, b in zip(starts_, starts_[1:])):
            return None
        index = cls()
        index.starts, index.ends, index.clips = starts_, ends_, clips
        index.longest = max((e - s for s, e in zip(starts_, ends_)), default=0.0)  # recomputed, not trusted
        return index

    def add(self, clip: str, start: float, end: float) -> None:
        """Insert one clip; appending in stream order is O(1)."""
        if not self.starts or start >= self.starts[-1]:
            i = len(self.starts)
        else:
            i = bisect.bisect_right(self.starts, start)
        self.starts.insert(i, start)
        self.ends.insert(i, end)
        self.clips.insert(i, clip)
        self.longest = max(self.longest, end - start)

    def spans_between(self, a: float, b: float) -> list[ClipSpan]:
        if b < a:
            raise UsageError(f"--between {a:g} {b:g}: the end is before the start")
        lo = bisect.bisect_left(self.starts, a - self.longest)
        hi = bisect.bisect_right(self.starts, b)
        return [
            ClipSpan(self.clips[i], self.starts[i], self.ends[i])
            for i in range(lo, hi)
            if self.ends[i] >= a
        ]

    def between(self, a: float, b: float) -> list[str]:
        return [s.clip for s in self.spans_between(a, b)]

    def at(self, t: float) -> list[str]:
        return self.between(t, t)

    @property
    def span(self) -> tuple[float, float] | None:
        if not self.clips:
            return None
        return self.starts[0], max(self.ends)


# --- binding ?g into a user's query --------------------------------------------------------------

# Tokens that can hide braces or keywords: strings, IRIs, comments.
_SKIP = re.compile(
    r'"""(?:[^"\\]|\\.|"(?!""))*"""|\'\'\'(?:[^\'\\]|\\.|\'(?!\'\'))*\'\'\''
    r'|"(?:[^"\\\n]|\\.)*"|\'(?:[^\'\\\n]|\\.)*\'|<[^<>"{}|^`\\\s]*>|#[^\n]*'
)


def strip_opaque(query: str) -> str:
    """The query with strings, IRIs and comments blanked out (same length, same positions)."""
    return _SKIP.sub(lambda m: " " * len(m.group(0)), query)


def _where_brace(query: str) -> int:
    """Index of the `{` that opens the query's top-level WHERE group."""
    code = strip_opaque(query)
    m = re.search(r"\bWHERE\s*\{", code, re.I)
    if m:
        # the first WHERE at depth 0 (a CONSTRUCT template or a sub-select sits deeper)
        depth = 0
        for i, ch in enumerate(code):
            if ch == "{":
                if depth == 0 and re.search(r"\bWHERE\s*$", code[:i], re.I):
                    return i
                depth += 1
            elif ch == "}":
                depth -= 1
    form = re.search(r"\b(SELECT|ASK|DESCRIBE|CONSTRUCT)\b", code, re.I)
    if form is None:
        raise UsageError("--at/--between need a SELECT, ASK, CONSTRUCT or DESCRIBE query")
    if form.group(1).upper() == "CONSTRUCT":  # CONSTRUCT { template } WHERE ... handled above
        raise UsageError("--at/--between: cannot find the WHERE clause of this CONSTRUCT query")
    i = code.find("{", form.end())
    if i < 0:
        raise UsageError("--at/--between: the query has no WHERE group to bind ?g in")
    return i


def bind_graphs(query: str, graphs: list[str], var: str = "g") -> str:
    """Inject `VALUES ?var { <g1> ... }` at the head of the query's WHERE group."""
    code = strip_opaque(query)
    if not re.search(rf"[?$]{re.escape(var)}\b", code):
        raise UsageError(
            f"--at/--between bind ?{var} to the clip graphs in range: write the query with "
            f"GRAPH ?{var} {{ ... }} (or ?event rs:observedIn ?{var})"
        )
    i = _where_brace(query)
    values = f" VALUES ?{var} {{ " + " ".join(f"<{g}>" for g in graphs) + " } "
    return query[: i + 1] + values + query[i + 1 :]
