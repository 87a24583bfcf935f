"""Files rsk writes for itself and reads back later (caches, indexes beside a store), read as the
untrusted input they are: a store folder or a cache directory can come from someone else.

    data = read_json(path)                    # None: missing, a link, too big, not JSON, too deep
    write_atomic(path, b"...")                # a fresh file renamed over `path`; never through a link
    is_iri("urn:rsk:run:a/clip/3")            # True: safe to write as <...> in SPARQL or N-Triples

A reader that gets None, or data that fails its own checks, rebuilds what the file held; nothing
read from such a file is ever executed or pasted into a query unchecked. Standard library only,
so the time index at the bottom of kb can use it.
"""
from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

MAX_CACHE_BYTES = 256 << 20  # a cache file larger than this is not read (a day-long store's is ~10 MB)

# SPARQL's IRIREF (and N-Triples'): an absolute IRI with none of <>"{}|^`\ and no space or control
_IRI = re.compile(r"[A-Za-z][A-Za-z0-9+.\-]*:[^<>\"{}|^`\\\x00-\x20]*")


def is_iri(text: Any) -> bool:
    """Whether `text` is a string that can be written as <text> in SPARQL without changing the query."""
    return isinstance(text, str) and _IRI.fullmatch(text) is not None


def is_number(value: Any) -> bool:
    """A finite int or float (not a bool): what a time or a count read back must be."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def read_bytes(path: Path, limit: int = MAX_CACHE_BYTES) -> bytes | None:
    """The bytes of a regular file at `path` (not through a symbolic link), or None when it is
    missing, a link or anything but a regular file, unreadable or bigger than `limit`."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        with os.fdopen(fd, "rb") as f:
            fd = -1
            st = os.fstat(f.fileno())
            if not _regular(st) or st.st_size > limit:
                return None
            chunks, size = [], 0
            while size <= limit and (chunk := f.read(min(1 << 24, limit + 1 - size))):  # never a limit-sized buffer
                chunks.append(chunk)
                size += len(chunk)
            data = b"".join(chunks)
    except OSError:
        return None
    finally:
        if fd >= 0:
            os.close(fd)
    return data if len(data) <= limit else None


def read_json(path: Path, limit: int = MAX_CACHE_BYTES) -> Any:
    """The JSON value in the file at `path`, or None when it cannot be read (see read_bytes), is not
    UTF-8 JSON, or nests too deeply for the parser."""
    data = read_bytes(path, limit)
    if data is None:
        return None
    try:
        return json.loads(data)
    except (ValueError, RecursionError):
        return None


def write_atomic(path: Path, data: bytes, mode: int = 0o644) -> None:
    """Write `data` to a new file beside `path` and rename it over `path`: a reader sees the old file
    or the new one, and a link planted at `path` or at a temporary name is replaced, never written
    through. Raises OSError (a read-only folder); the temporary file is then removed."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def is_regular_file(path: Path) -> bool:
    """Whether `path` itself (not a link's target) is a regular file."""
    try:
        return _regular(os.lstat(path))
    except OSError:
        return False


def _regular(st: os.stat_result) -> bool:
    import stat

    return stat.S_ISREG(st.st_mode)
