"""Wall time of `rsk reason` as a user sees it (a new process, Python start included), cold and cached.

    .venv/bin/python benchmarks/bench_reason.py [--repeat 5] [--also NAME=FILE.owl ...]

Cold: a fresh cache directory, so owlready2 loads the file and HermiT runs in a new JVM. Cached:
the same command again; the report comes from the cache and neither owlready2 nor Java starts.
`--also` adds the rows of another ontology file (such as an earlier version of the bundled one, for a
side-by-side comparison in the same run). Prints a markdown table (median and best of --repeat runs).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RSK = str(Path(sys.executable).with_name("rsk"))
AUTHORS = ROOT.parent / "shared" / "reference" / "authors_object_onto.owl"


CPU: list[float] = []  # CPU seconds (user + system) of each timed process, children included


def timed(cmd: list[str], env: dict) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed: {proc.stderr.decode()[-500:]}")
    return elapsed


def series(cmd: list[str], env: dict, repeat: int) -> tuple[float, float, float]:
    """(median wall, best wall, median CPU) of `repeat` runs."""
    del CPU[:]
    walls = [timed(cmd, env) for _ in range(repeat)]
    return statistics.median(walls), min(walls), statistics.median(CPU)


def measure(name: str, args: list[str], repeat: int) -> list[tuple[str, float, float, float]]:
    cold, cached, cold_cpu, cached_cpu = [], [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "RSK_CACHE_DIR": cache}
            cold.append(timed([RSK, "reason", *args], env))
            cold_cpu.append(CPU.pop())
            cached.append(timed([RSK, "reason", *args], env))
            cached_cpu.append(CPU.pop())
    return [(f"{name}, cold", statistics.median(cold), min(cold), statistics.median(cold_cpu)),
            (f"{name}, cached", statistics.median(cached), min(cached), statistics.median(cached_cpu))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--also", action="append", default=[], metavar="NAME=FILE",
                        help="also time `rsk reason --ontology FILE`, in rows called NAME")
    args = parser.parse_args()
    repeat = args.repeat
    load = os.getloadavg()[0]
    rows = [("`python -c pass` (interpreter start)", *series([sys.executable, "-c", "pass"], dict(os.environ), repeat)),
            ("`rsk --help` (CLI start, with rich help)", *series([RSK, "--help"], dict(os.environ), repeat))]
    rows += measure("`rsk reason` (bundled ontology)", [], repeat)
    rows += measure("`rsk reason` ours + SOMA bridge",
                    ["--ontology", str(ROOT / "ontology/robot_semantics.owl"), "--ontology", str(ROOT / "ontology/bridges/soma.owl")],
                    repeat)
    for also in args.also:
        name, _, path = also.partition("=")
        rows += measure(f"`rsk reason` {name}", ["--ontology", path], repeat)
    if AUTHORS.exists():
        rows += measure("`rsk reason` authors' ontology", ["--ontology", str(AUTHORS)], repeat)
    print(f"| run ({os.cpu_count()} CPUs, load average {load:.1f} at start) | median wall s | best wall s | median CPU s |")
    print("| --- | ---: | ---: | ---: |")
    for name, median, best, cpu in rows:
        print(f"| {name} | {median:.2f} | {best:.2f} | {cpu:.2f} |")


if __name__ == "__main__":
    main()
