"""Running `rsk` in a child process with hard limits, for hostile inputs and faults.

    r = run_rsk("sparql", "g.trig", "--file", "deep.rq")   # at most 10 s of CPU and 1 GiB
    assert r.code == 2 and r.one_line

The child gets RLIMIT_AS (memory) and RLIMIT_CPU (processor time) and its CPU time and peak
memory are read back from wait4(); a wall-clock guard only catches a hang, so a busy machine slows
these tests down but does not fail them.
"""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

RSK = Path(sys.executable).with_name("rsk")
CPU_LIMIT = 10.0  # seconds of processor time an input may cost
MEM_LIMIT = 1 << 30  # bytes of address space


@dataclass
class Run:
    code: int
    out: str
    err: str
    cpu: float  # user + system seconds of the child
    peak: int  # its largest resident set, bytes

    @property
    def lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]

    @property
    def one_line(self) -> bool:
        """stderr is exactly one `rsk: error: ...` line, with no traceback or panel."""
        return len(self.lines) == 1 and self.lines[0].startswith("rsk: error: ")


def run_rsk(*args: str, cwd: Path | None = None, env: dict | None = None, cpu: float = CPU_LIMIT,
            memory: int = MEM_LIMIT, wall: float = 180.0, stdin: bytes | None = None) -> Run:
    def limits() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        resource.setrlimit(resource.RLIMIT_CPU, (int(cpu) + 1, int(cpu) + 2))

    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = subprocess.Popen([str(RSK), *map(str, args)], stdout=out, stderr=err, cwd=cwd,
                             env={**os.environ, **(env or {})}, preexec_fn=limits,
                             stdin=subprocess.PIPE if stdin is not None else subprocess.DEVNULL)
        if stdin is not None:
            p.stdin.write(stdin)
            p.stdin.close()
        guard = threading.Timer(wall, p.kill)
        guard.start()
        try:
            _, status, usage = os.wait4(p.pid, 0)
        finally:
            guard.cancel()
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Run(p.returncode, out.read().decode(errors="replace"), err.read().decode(errors="replace"),
                   usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024)


def within_limits(run: Run) -> bool:
    return run.cpu < CPU_LIMIT and run.peak < MEM_LIMIT
