"""Outputs checked before the work that fills them: a run must not find out at its end that it
cannot write.

    check_writable(Path("run.trig"), "--out")   # UsageError (exit 2) when it cannot be written
"""
from __future__ import annotations

import os
from pathlib import Path

from rsk.errors import UsageError


def check_writable(path: Path | None, flag: str = "-o") -> None:
    """Fail before any work when `path` cannot be written: a folder, a file under a file, a
    read-only place. Creates nothing (a probe file in the nearest existing folder is removed)."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a folder; give a file name")
    folder = path.parent
    while not folder.exists():
        if folder == folder.parent:
            break
        folder = folder.parent
    if not folder.is_dir():
        raise UsageError(f"{flag} {path}: {folder} is a file, not a folder; pick another path")
    probe = folder / f".rsk-probe-{os.getpid()}"
    try:
        probe.touch(exist_ok=False)
        probe.unlink()
        if path.exists() and not os.access(path, os.W_OK):
            raise PermissionError(13, "Permission denied")
    except FileExistsError:
        pass
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot write there ({exc.strerror or exc}); pick another path") from None
