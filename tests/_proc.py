"""Running `rsk` in a child process with hard limits, for hostile inputs and faults.

    r = run_rsk("sparql", "g.trig", "--file", "deep.rq")   # at most 10 s of CPU and 1 GiB
    assert r.code == 2 and r.one_line

The child gets RLIMIT_AS (memory) and RLIMIT_CPU (processor time) and its CPU time and peak
memory are read back from wait4(); a wall-clock guard only catches a hang, so a busy machine slows
these tests down but does not fail them.
"""
from __future__ import annotations

import os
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


# The child is started by a small launcher that forks it from its own few-MiB image and reports
# its CPU time and peak memory. Forking rsk straight from pytest would count pytest's pages: Linux
# keeps a process's largest resident set across exec, so once earlier tests had loaded the
# captioner in-process (1.1 GB), every child "peaked" at 1.1 GB before it ran a line of rsk.
_LAUNCHER = """
import os, resource, sys
memory, cpu, report = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
pid = os.fork()
if pid == 0:
    os.close(report)
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu + 1, cpu + 2))
    os.execv(sys.argv[4], sys.argv[4:])
_, status, usage = os.wait4(pid, 0)
os.write(report, b"%d %r %d" % (os.waitstatus_to_exitcode(status), usage.ru_utime + usage.ru_stime,
                                usage.ru_maxrss))
"""


def run_rsk(*args: str, cwd: Path | None = None, env: dict | None = None, cpu: float = CPU_LIMIT,
            memory: int = MEM_LIMIT, wall: float = 180.0, stdin: bytes | None = None) -> Run:
    read, write = os.pipe()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        try:
            p = subprocess.Popen([sys.executable, "-I", "-S", "-c", _LAUNCHER, str(memory), str(int(cpu)),
                                  str(write), str(RSK), *map(str, args)],
                                 stdout=out, stderr=err, cwd=cwd, env={**os.environ, **(env or {})},
                                 pass_fds=(write,), start_new_session=True,
                                 stdin=subprocess.PIPE if stdin is not None else subprocess.DEVNULL)
        finally:
            os.close(write)
        if stdin is not None:
            p.stdin.write(stdin)
            p.stdin.close()
        guard = threading.Timer(wall, os.killpg, (p.pid, 9))  # the launcher and rsk share a group
        guard.start()
        try:
            with os.fdopen(read, "rb") as report:
                fields = report.read().split()
            p.wait()
        finally:
            guard.cancel()
        out.seek(0)
        err.seek(0)
        if len(fields) != 3:  # the launcher itself was killed (the wall guard)
            return Run(-9, out.read().decode(errors="replace"), err.read().decode(errors="replace"),
                       float("nan"), 0)
        code, used, peak = int(fields[0]), float(fields[1]), int(fields[2])
        return Run(code, out.read().decode(errors="replace"), err.read().decode(errors="replace"),
                   used, peak * 1024)


def within_limits(run: Run) -> bool:
    return run.cpu < CPU_LIMIT and run.peak < MEM_LIMIT
