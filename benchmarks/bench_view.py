"""How long `rsk draw` and `rsk view` take as a run grows; prints a markdown table.

    .venv/bin/python benchmarks/bench_view.py [--clips 100 1000 10000]

Runs are written by the real writer (rsk.kb.graph.dynamic_graph, in-memory store) from a repeating
grasp -> hold -> pour -> release -> none task over two objects; that writing is not timed. Timed:
reading the store into the drawing's tables, drawing the whole run to SVG (Graphviz dot), and
building the HTML report (one Graphviz layout, SPARQL answers, JSON). Opening the page in a browser
is timed by tests/kb/views/test_viewer.py::test_thousand_clips_open_in_under_two_seconds.
"""
from __future__ import annotations

import argparse
import time

from rsk.kb.views.draw import draw, read_quads
from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.views.viewer import build_report

CAPTIONS = (
    "wam grasp glass_cup", "wam hold glass_cup", "wam pour cold_water from glass_cup to centric_bowl",
    "wam release glass_cup", "none", "human grasp plastic_bottle",
    "human pour cold_milk from plastic_bottle to glass_mug", "human release plastic_bottle",
)


def run(n: int) -> DynamicGraph:
    dg = DynamicGraph(None, base=f"urn:rsk:run:bench-{n}/")
    for k in range(n):
        dg.add_clip(CAPTIONS[k % len(CAPTIONS)], 15 * k, 15 * k + 29, 30.0, confidence=0.5 + (k % 50) / 100)
    return dg


def best(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    build_report(run(4).store)  # warm the ontology caches once
    print("| clips | quads | read store (s) | draw SVG (s) | build report (s) | report size (MB) |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for n in args.clips:
        dg = run(n)
        store = dg.store
        t_read, _ = best(lambda: read_quads(store), args.repeat)
        t_draw, svg = best(lambda: draw(store, fmt="svg"), args.repeat)
        t_view, page = best(lambda: build_report(store), args.repeat)
        print(f"| {n:,} | {len(store):,} | {t_read:.2f} | {t_draw:.2f} | {t_view:.2f} | {len(page.encode()) / 1e6:.2f} |")


if __name__ == "__main__":
    main()
