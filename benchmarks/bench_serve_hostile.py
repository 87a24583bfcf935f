"""`rsk serve` under attack: memory and answers for the deep query, the SERVICE probe, a 2 GB answer
and a forged note, side by side with an ordinary query, in one run.

    .venv/bin/python benchmarks/bench_serve_hostile.py          # prints a markdown table

Starts `rsk serve` (default limits unless --max-result-mb is given) on a store holding the demo run,
and reads the peak resident memory (VmHWM, Linux /proc) of `rsk serve` and of its Oxigraph server
after each request, and the time each took. The 2 GB answer is a three-way cartesian product of the
store (2,214^3 rows, terabytes as JSON); the proxy streams it and cuts it at --max-result-mb.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RSK = Path(sys.executable).with_name("rsk")
COUNT = "SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }"


def hwm(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmHWM:"))


def child_of(pid: int) -> int:
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        return int(entry)
            except (OSError, ValueError):
                pass
    raise SystemExit("no Oxigraph child found")


def ask(url: str, query: str, read_all: bool = True) -> tuple[str, int]:
    request = urllib.request.Request(url, data=urllib.parse.urlencode({"query": query}).encode(),
                                     headers={"Content-Type": "application/x-www-form-urlencoded",
                                              "Accept": "application/sparql-results+json"})
    got, body = 0, b""
    try:
        with urllib.request.urlopen(request, timeout=600) as response:
            while chunk := response.read(1 << 20):
                got += len(chunk)
                body = body if len(body) > 4096 else body + chunk
            if query == COUNT:
                n = json.loads(body)["results"]["bindings"][0]["n"]["value"]
                return f"HTTP {response.status}, {int(n):,} quads", got
            return f"HTTP {response.status}", got
    except urllib.error.HTTPError as exc:
        return f"HTTP {exc.code}: {exc.read().decode().strip()[:70]}", got
    except Exception as exc:  # the cut answer: the connection closes before the last chunk
        return f"cut ({type(exc).__name__})", got


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--max-result-mb", type=float, default=None, help="rsk serve's cap (default: its own)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "demo.store"
        subprocess.run([str(RSK), "merge", str(ROOT / "examples" / "demo_graph.trig"), "-o", str(store)],
                       check=True, capture_output=True)
        extra = ["--max-result-mb", str(args.max_result_mb)] if args.max_result_mb else []
        serve = subprocess.Popen([str(RSK), "serve", str(store), "--port", "0", *extra],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        while not (store / "rsk-serve.json").exists():
            time.sleep(0.1)
        note = json.loads((store / "rsk-serve.json").read_text())
        url, oxigraph = note["query_url"], child_of(serve.pid)
        rows = []

        def row(name: str, run) -> None:
            started = time.perf_counter()
            outcome, size = run()
            rows.append((name, outcome, size, time.perf_counter() - started, hwm(serve.pid), hwm(oxigraph)))

        row("idle (after start)", lambda: ("-", 0))
        row("ordinary query (count every quad)", lambda: ask(url, COUNT))
        row("deep query, 5,000 nested groups", lambda: ask(url, "SELECT * WHERE " + "{ " * 5000 + "?s ?p ?o"
                                                           + " }" * 5000))
        row("SERVICE probe to a loopback URL", lambda: ask(url, "SELECT * WHERE { SERVICE <http://127.0.0.1:9/> "
                                                           "{ ?s ?p ?o } }"))
        row("2 GB answer (cartesian product)", lambda: ask(url, "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i }"))

        def forged():
            (store / "rsk-serve.json").write_text(json.dumps({**note, "write_url": "http://127.0.0.1:9", "pid": 1}))
            done = subprocess.run([str(RSK), "merge", str(ROOT / "examples" / "demo_human.trig"), "-o", str(store)],
                                  capture_output=True, text=True)
            (store / "rsk-serve.json").write_text(json.dumps(note))
            return f"merge exit {done.returncode}", 0

        row("forged note (pid 1, another URL), then merge", forged)
        row("ordinary query again", lambda: ask(url, COUNT))
        serve.send_signal(signal.SIGTERM)
        serve.wait(timeout=60)
    print(f"rsk serve {'--max-result-mb ' + str(args.max_result_mb) if args.max_result_mb else '(default limits)'}; "
          "peak memory is VmHWM, the most resident memory since start\n")
    print("| request | answer | bytes read | seconds | rsk serve peak MiB | Oxigraph peak MiB |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for name, outcome, size, seconds, a, b in rows:
        print(f"| {name} | {outcome} | {size:,} | {seconds:.2f} | {a / 2**20:.0f} | {b / 2**20:.0f} |")


if __name__ == "__main__":
    main()
