"""`rsk caption` of a 1-second 640x480 video as a new process: wall and CPU time, onnxruntime vs torch.

    .venv/bin/python benchmarks/bench_startup.py --repeat 5        # prints a markdown table

Each row is a fresh `rsk caption VIDEO --out FILE` process (Python start, imports, the checkpoint,
the backbone session, 30 frames, one clip, the linker, the graph written), with the exported ONNX
files cached as they are after the first run. `--runtime onnx` is the default; `--runtime torch` is
the PyTorch path beside it. The import check runs `python -X importtime` on the default command and
lists which of torch, onnxruntime, cv2, rdflib, typer it imported and how long each took. The
"linker" row times what the ontology linker costs in a fresh process (parsing the RDF/XML ontology
and indexing its labels), the part a cached ontology index takes away.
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
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))
RSK = str(Path(sys.executable).parent / "rsk")


def timed(argv: list[str], env: dict | None = None) -> tuple[float, float, str]:
    """Wall seconds, CPU seconds (user + system of the child) and stderr of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed:\n{proc.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), proc.stderr


def import_times(stderr: str, names: tuple[str, ...]) -> dict[str, float]:
    """Cumulative import seconds of top-level packages from `-X importtime` output."""
    out = {}
    for line in stderr.splitlines():
        if not line.startswith("import time:"):
            continue
        parts = line.split("|")
        if len(parts) == 3 and parts[2].strip() in names:
            out[parts[2].strip()] = max(out.get(parts[2].strip(), 0.0), int(parts[1]) / 1e6)
    return out


def main(argv: list[str] | None = None) -> None:
    from bench_caption import make_video

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    video = make_video(ROOT / "build" / "bench" / "caption_640x480_30.mp4", 30)
    out = Path(tempfile.mkdtemp(prefix="rsk-bench-startup-")) / "one.ttl"
    rows = {
        "`python -c pass`": [sys.executable, "-c", "pass"],
        "`rsk --help`": [RSK, "--help"],
        "linker: parse the ontology + index its labels": [
            sys.executable, "-c", "from rsk.kb.ontology.linking import Linker; Linker.default()"],
        "`rsk caption` 1 s 640x480, `--runtime onnx` (default)": [RSK, "caption", str(video), "--out", str(out), "--no-progress"],
        "`rsk caption` 1 s 640x480, `--runtime torch`": [RSK, "caption", str(video), "--out", str(out), "--no-progress",
                                                          "--runtime", "torch"],
    }
    for argv_ in rows.values():  # warm: exports (torch row) and the OS file cache
        timed(argv_)
    load = os.getloadavg()[0]
    results = {}
    for _ in range(args.repeat):  # interleaved, so load changes hit every row alike
        for name, argv_ in rows.items():
            results.setdefault(name, []).append(timed(argv_)[:2])
    _, _, stderr = timed([sys.executable, "-X", "importtime", RSK, "caption", str(video), "--out", str(out), "--no-progress"])
    imports = import_times(stderr, ("torch", "onnxruntime", "cv2", "rdflib", "typer", "numpy", "pyoxigraph", "networkx"))
    print(f"{os.cpu_count()} CPU cores; load average (1 min) {load:.2f} before, {os.getloadavg()[0]:.2f} after; "
          f"{args.repeat} runs per row, interleaved")
    print()
    print("| process | median wall s | best wall s | median CPU s |")
    print("| --- | ---: | ---: | ---: |")
    for name, values in results.items():
        walls, cpus = [w for w, _ in values], [c for _, c in values]
        print(f"| {name} | {statistics.median(walls):.2f} | {min(walls):.2f} | {statistics.median(cpus):.2f} |")
    print()
    print("`python -X importtime` of the default `rsk caption` (cumulative seconds; absent = never imported):")
    print()
    print("| package | imported | s |")
    print("| --- | --- | ---: |")
    for name in ("torch", "onnxruntime", "cv2", "numpy", "rdflib", "networkx", "pyoxigraph", "typer"):
        print(f"| {name} | {'yes' if name in imports else 'no'} | {imports.get(name, 0.0):.2f} |")


if __name__ == "__main__":
    main()
