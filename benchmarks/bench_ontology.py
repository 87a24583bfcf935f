"""Benchmark: building the ontology index for linking, from the RDF/XML file or from its JSON cache.

    .venv/bin/python benchmarks/bench_ontology.py [--repeat 5]

Each measurement is a new Python process (what `rsk caption` pays at start-up): it imports the
linker, then builds `Linker.default()` (the bundled ontology's `Ontology` index and the linker's
name table) and links one word. "parse" reads the RDF/XML with rdflib every time (no cache, as
before the index existed), "cold" with an empty cache directory (parse, build, write the JSON),
"cached" from the JSON the previous run wrote. Prints a markdown table of medians.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from rsk.kb.ontology.index import Ontology
from rsk.kb.ontology.linking import Linker
t1 = time.perf_counter()
onto = Ontology.load(use_cache=sys.argv[1] != "parse")
t2 = time.perf_counter()
linker = Linker.for_ontology(onto)
link = linker.link("glass_cup")
t3 = time.perf_counter()
assert link.method == "exact", link
print(json.dumps({"import": t1 - t0, "index": t2 - t1, "linker": t3 - t2, "parsed": onto._graph is not None}))
"""


def run(mode: str, cache: str) -> dict:
    env = dict(os.environ, RSK_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", CHILD, mode], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    rows = {"parse": [], "cold": [], "cached": []}
    with tempfile.TemporaryDirectory() as shared:
        for i in range(args.repeat):
            rows["parse"].append(run("parse", shared))
            with tempfile.TemporaryDirectory() as fresh:
                rows["cold"].append(run("cold", fresh))
            run("cached", shared)  # make sure the shared cache holds this file's index
            rows["cached"].append(run("cached", shared))
    print("| index built from | runs | import (s) | Ontology index (s) | linker + first link (s) | "
          "index + linker (s) | RDF/XML parsed |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | --- |")
    words = {"parse": "the RDF/XML, no cache", "cold": "the RDF/XML, cache written", "cached": "the JSON cache"}
    for mode, results in rows.items():
        med = {k: statistics.median(r[k] for r in results) for k in ("import", "index", "linker")}
        both = statistics.median(r["index"] + r["linker"] for r in results)
        print(f"| {words[mode]} | {len(results)} | {med['import']:.3f} | {med['index']:.3f} | "
              f"{med['linker']:.3f} | {both:.3f} | {'yes' if results[0]['parsed'] else 'no'} |")
    print(f"\n(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs while this ran)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
