"""Benchmark of the command language and G_e: parse + link per sentence, G_e per class, cold and warm.

    .venv/bin/python benchmarks/bench_command.py [--ontology FILE] [--repeat 5]

Prints a markdown table. "cold" is a fresh cache (the first sentence or entity after loading), "warm"
is the cached path every later clip of a stream takes.
"""
from __future__ import annotations

import argparse
import itertools
import statistics
import time
from pathlib import Path

from rdflib import OWL, RDF, URIRef

from rsk.kb.ontology.command import Linker, parse
from rsk.kb.ontology.knowledge import _index, entity_graph, load_graph

MANIPULATORS = ["human", "wam"]
OBJECTS = ["glass_cup", "centric_mug", "plastic_bottle", "iron_pot", "cereal_box", "paper_cup"]
SUBSTANCES = ["cold_water", "water", "hot_milk", "rice", "pasta", "cold_oil"]
CONTAINERS = ["centric_bowl", "glass_mug", "blender_cup", "iron_pan"]


def sentences() -> list[str]:
    """Every sentence form of the RS-RGBD vocabulary, over a grid of its words."""
    out = ["none"]
    for m in MANIPULATORS:
        out += [f"{m} none", f"{m} empty_move", f"{m} move empty"]
        for a, o in itertools.product(["grasp", "release", "hold", "move"], OBJECTS):
            out.append(f"{m} {a} {o}")
            out.append(f"{m} {a} {o} with {SUBSTANCES[len(o) % len(SUBSTANCES)]}")
        for s, c1, c2 in itertools.product(SUBSTANCES, CONTAINERS, CONTAINERS):
            if c1 != c2:
                out.append(f"{m} pour {s} from {c1} to {c2}")
        for o in OBJECTS:
            out += [f"{m} point to {o}", f"{m} intend grasp {o}"]
    return out


def median_us(fn, items, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        for item in items:
            start = time.perf_counter()
            fn(item)
            times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ontology", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    start = time.perf_counter()
    graph = load_graph(args.ontology)
    load_s = time.perf_counter() - start
    start = time.perf_counter()
    linker = Linker(graph)
    index_ms = (time.perf_counter() - start) * 1e3
    corpus = sentences()
    # cold link: a fresh cache for every sentence (every word is looked up in the index)
    times = []
    for sentence in corpus:
        linker.clear_cache()
        start = time.perf_counter()
        parse(sentence, linker)
        times.append(time.perf_counter() - start)
    cold_parse = statistics.median(times) * 1e6
    warm_parse = median_us(lambda s: parse(s, linker), corpus, args.repeat)
    typo = ["centric_mugg", "glas_cup", "plastic_botle", "flying_saucer", "cold_watr"]
    close_link = []
    for word in typo:
        linker.clear_cache()
        start = time.perf_counter()
        linker.link(word)
        close_link.append(time.perf_counter() - start)

    classes = sorted(c for c in graph.subjects(RDF.type, OWL.Class) if isinstance(c, URIRef))
    start = time.perf_counter()
    index = _index(graph)
    g_index_ms = (time.perf_counter() - start) * 1e3
    index.cache.clear()
    cold = []
    for cls in classes:
        start = time.perf_counter()
        entity_graph(cls, graph)
        cold.append(time.perf_counter() - start)
    warm = median_us(lambda c: entity_graph(c, graph), classes, args.repeat)
    cold_depth1 = []
    for cls in classes:
        start = time.perf_counter()
        entity_graph(cls, graph, depth=1)
        cold_depth1.append(time.perf_counter() - start)
    sizes = [entity_graph(c, graph).number_of_edges() for c in classes]

    name = args.ontology.name if args.ontology else "bundled robot_semantics.owl"
    print(f"ontology: {name}, {len(graph)} triples, {len(classes)} classes; "
          f"{len(corpus)} sentences; load {load_s:.2f} s; linker index {index_ms:.1f} ms; "
          f"G_e index {g_index_ms:.1f} ms\n")
    print("| measure | median |")
    print("| --- | --- |")
    print(f"| parse + link, warm (link cache hit) | {warm_parse:.1f} µs / sentence |")
    print(f"| parse + link, cold link cache | {cold_parse:.1f} µs / sentence |")
    print(f"| close match / unknown of one typo, uncached | {statistics.median(close_link) * 1e6:.0f} µs / word |")
    print(f"| G_e full depth, warm (cached) | {warm:.2f} µs / entity |")
    print(f"| G_e full depth, cold (first query) | {statistics.median(cold) * 1e6:.0f} µs / entity (max {max(cold) * 1e3:.1f} ms) |")
    print(f"| G_e depth 1, cold | {statistics.median(cold_depth1) * 1e6:.0f} µs / entity |")
    print(f"| G_e full depth size | median {statistics.median(sizes):.0f} edges (max {max(sizes)}) |")


if __name__ == "__main__":
    main()
