"""Benchmark the dynamic graph: ingest rate, and time-windowed queries as the stream grows.

    .venv/bin/python benchmarks/bench_dynamic_graph.py [--hours 1 6 24] [--rdflib-clips 1200 3600]

Builds a day-long stream (a clip every 0.5 s at 30 fps: 172,800 clips) through
DynamicGraph.add_clip into an embedded on-disk store in a temporary directory (not kept): the
first stage one transaction per clip (ingest rate), later stages bulk-loaded from the same
bodies and compacted. At 1 h, 6 h and 24 h of stream it measures the median `--between` query
over a 10 s window (time index -> VALUES ?g) and the same question as a FILTER scan; then cold
read-only readers of the finished store; then rdflib's in-memory store at the sizes it can
hold. Prints markdown tables.
"""
from __future__ import annotations

import argparse
import random
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import pyoxigraph as ox

from rsk.kb.dynamic_graph import DynamicGraph
from rsk.kb.sources import load_source, serialize, sparql, time_index
from rsk.kb.store import EmbeddedStore

RS = "https://w3id.org/rsk/onto#"
FPS, WINDOW, STRIDE = 30.0, 30, 15
CAPTIONS = [  # a task loop as the RS-RGBD command language captions it
    "none", "wam empty_move", "wam grasp glass_cup", "wam grasp glass_cup",
    "wam hold glass_cup with cold_water", "wam pour cold_water from glass_cup to centric_bowl",
    "wam pour cold_water from glass_cup to centric_bowl", "wam release glass_cup",
    "human grasp paper_cup", "human pour hot_water from paper_cup to glass_mug",
    "human release paper_cup", "human point to rice_bag",
]
WINDOWED = f"SELECT ?g ?t WHERE {{ GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }}"
SCAN = (f"SELECT ?g ?t WHERE {{ ?g <{RS}startSeconds> ?s ; <{RS}endSeconds> ?end "
        f"FILTER(?s <= B_ && ?end >= A_) GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }}")


def scan(a: float, b: float) -> str:
    return SCAN.replace("A_", repr(a)).replace("B_", repr(b))


class BulkStore(EmbeddedStore):
    """The embedded store, grown fast for the query measurements: add_clip's bodies are
    buffered and bulk-loaded 5,000 clips at a time (ingest is measured on the normal path)."""

    def __init__(self, path):
        super().__init__(path)
        self.buffer: list[str] = []

    def write(self, body: str) -> None:
        self.buffer.append(body)
        if len(self.buffer) >= 5000:
            self.flush()

    def flush(self) -> None:
        if self.buffer:
            self.ox.bulk_load("".join(self.buffer).encode(), ox.RdfFormat.TRIG)
            self.buffer = []


def add_clips(dg: DynamicGraph, start: int, stop: int, rng: random.Random) -> float:
    t = time.perf_counter()
    for k in range(start, stop):
        f = k * STRIDE
        dg.add_clip(CAPTIONS[(k // 3) % len(CAPTIONS)], f, f + WINDOW - 1, FPS,
                    confidence=0.9, token_probs=[0.95, 0.9, 0.97, 0.92])
    return time.perf_counter() - t


def timed(fn, reps: int) -> tuple[float, int]:
    times, n = [], 0
    for i in range(reps):
        t = time.perf_counter()
        n = fn(i)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000, n


def windows(clips: int, reps: int, rng: random.Random) -> list[float]:
    span = clips * STRIDE / FPS
    return [rng.uniform(0, span - 10) for _ in range(reps)]


def bench_oxigraph(hours: list[float], reps: int, optimize: bool = True) -> list[dict]:
    rng = random.Random(1)
    tmp = Path(tempfile.mkdtemp(prefix="rsk-bench-"))
    rows = []
    try:
        store = EmbeddedStore(tmp / "store")
        dg = DynamicGraph(store, base="urn:rsk:run:bench/")
        done = 0
        for stage, h in enumerate(sorted(hours)):
            clips = int(h * 3600 * FPS / STRIDE)
            if stage == 0:  # the real path: one transaction per clip
                ingest = (clips - done) / add_clips(dg, done, clips, rng)
            else:  # same bodies, bulk-loaded, to reach a day of stream in minutes
                ingest = float("nan")
                if not isinstance(store, BulkStore):
                    store.close()
                    store = BulkStore(tmp / "store")
                    dg.store = store
                add_clips(dg, done, clips, rng)
                store.flush()
                if optimize:  # compact, as RocksDB does in the background for clip-by-clip writes
                    store.ox.optimize()
            done = clips
            store._rsk_time_index = None  # rebuild the index as a fresh reader would
            t = time.perf_counter()
            time_index(store)
            index_ms = (time.perf_counter() - t) * 1000
            starts = windows(clips, reps, rng)
            win_ms, n_win = timed(lambda i: len(sparql(store, WINDOWED, between=(starts[i], starts[i] + 10)).rows), reps)
            scan_reps = max(3, reps // 10)
            scan_ms, n_scan = timed(lambda i: len(store.query(scan(starts[i], starts[i] + 10)).rows), scan_reps)
            assert n_win == n_scan or scan_reps != reps
            rows.append(dict(hours=h, clips=clips, quads=len(store), ingest=ingest, index_ms=index_ms,
                             win_ms=win_ms, scan_ms=scan_ms, rows=n_win,
                             disk_mb=sum(p.stat().st_size for p in (tmp / "store").rglob("*") if p.is_file()) / 1e6))
            print(f"# {h:g} h: {clips} clips, ingest {ingest:.0f} clips/s, window {win_ms:.2f} ms, "
                  f"scan {scan_ms:.1f} ms", file=sys.stderr, flush=True)
        store.close()
        # cold readers of the finished store, as `rsk sparql STORE --between` is
        for label in ("first cold reader (scan, writes the index file)", "next cold reader (index file)"):
            t = time.perf_counter()
            reader = load_source(tmp / "store")
            index = time_index(reader)
            cold_ms = (time.perf_counter() - t) * 1000
            starts = windows(done, reps, rng)
            win_ms, _ = timed(lambda i: len(sparql(reader, WINDOWED, between=(starts[i], starts[i] + 10)).rows), reps)
            COLD.append((label, len(index), cold_ms, win_ms))
            reader.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rows


COLD: list[tuple[str, int, float, float]] = []


def bench_rdflib(sizes: list[int], reps: int) -> list[dict]:
    from rdflib import Dataset

    rng = random.Random(2)
    rows = []
    for clips in sizes:
        dg = DynamicGraph(None, base="urn:rsk:run:bench/")
        add_clips(dg, 0, clips, rng)
        data = serialize(dg.store, "nquads")
        t = time.perf_counter()
        ds = Dataset()
        ds.parse(data=data.decode(), format="nquads")
        load_s = time.perf_counter() - t
        index = time_index(dg.store)
        starts = windows(clips, reps, rng)

        def windowed(i):
            values = " ".join(f"<{c}>" for c in index.between(starts[i], starts[i] + 10))
            q = f"SELECT ?g ?t WHERE {{ VALUES ?g {{ {values} }} GRAPH ?g {{ ?e <{RS}observedIn> ?g ; a ?t }} }}"
            return len(list(ds.query(q)))

        win_ms, _ = timed(windowed, reps)
        scan_ms, _ = timed(lambda i: len(list(ds.query(scan(starts[i], starts[i] + 10)))), max(2, reps // 10))
        ox_ms, _ = timed(lambda i: len(sparql(dg.store, WINDOWED, between=(starts[i], starts[i] + 10)).rows), reps)
        rows.append(dict(clips=clips, quads=len(dg.store), load_s=load_s, win_ms=win_ms, scan_ms=scan_ms, ox_ms=ox_ms))
        print(f"# rdflib {clips} clips: window {win_ms:.1f} ms, scan {scan_ms:.0f} ms", file=sys.stderr, flush=True)
    return rows


def bench_raw_floor(clips: int = 2000) -> tuple[float, float]:
    """add_clip vs the store's own floor: loading the very same TriG bodies, one per transaction."""
    bodies: list[str] = []
    add_clips(DynamicGraph(None), 0, 3 * len(CAPTIONS), random.Random(0))  # load the ontology once
    tmp = Path(tempfile.mkdtemp(prefix="rsk-floor-"))
    try:
        store = EmbeddedStore(tmp / "a")
        real_write = store.write
        store.write = lambda body: (bodies.append(body), real_write(body))  # type: ignore[method-assign]
        dg = DynamicGraph(store, base="urn:rsk:run:floor/")
        ours = clips / add_clips(dg, 0, clips, random.Random(3))
        raw = ox.Store(str(tmp / "b"))
        t = time.perf_counter()
        for body in bodies:
            raw.load(body, ox.RdfFormat.TRIG)
        floor = clips / (time.perf_counter() - t)
        return ours, floor
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, nargs="+", default=[1, 6, 24])
    ap.add_argument("--rdflib-clips", type=int, nargs="*", default=[1200, 3600])
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--no-optimize", action="store_true",
                    help="measure the bulk-grown stages without compacting the store first")
    args = ap.parse_args()
    ours, floor = bench_raw_floor()
    print("## Ingest into the embedded store (one transaction per clip)\n")
    print("| path | clips/s |\n| --- | ---: |")
    print(f"| DynamicGraph.add_clip (parse cached, G_e once, TriG text) | {ours:,.0f} |")
    print(f"| pyoxigraph Store.load of the same bodies (the store's floor) | {floor:,.0f} |\n")
    rows = bench_oxigraph(args.hours, args.reps, optimize=not args.no_optimize)
    print("## 10 s window on the embedded store, as the stream grows\n")
    print("| stream | clips | quads | ingest clips/s | index build ms (live store) | `--between` median ms | FILTER scan median ms | scan / window |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        ingest = "bulk" if r["ingest"] != r["ingest"] else f"{r['ingest']:,.0f}"
        print(f"| {r['hours']:g} h | {r['clips']:,} | {r['quads']:,} | {ingest} | {r['index_ms']:,.0f} | "
              f"{r['win_ms']:.2f} | {r['scan_ms']:,.1f} | {r['scan_ms'] / r['win_ms']:,.0f}x |")
    print("\n## A finished store opened cold (read-only), as each `rsk sparql STORE --between` call does\n")
    print("| reader | clips | open + time index ms | `--between` median ms |\n| --- | ---: | ---: | ---: |")
    for label, n, cold_ms, win_ms in COLD:
        print(f"| {label} | {n:,} | {cold_ms:,.0f} | {win_ms:.2f} |")
    if args.rdflib_clips:
        rr = bench_rdflib(args.rdflib_clips, max(5, args.reps // 3))
        print("\n## rdflib Memory store, same graph and queries\n")
        print("| clips | quads | rdflib load s | rdflib window ms | rdflib FILTER scan ms | Oxigraph `--between` ms | rdflib / Oxigraph (window) |")
        print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for r in rr:
            print(f"| {r['clips']:,} | {r['quads']:,} | {r['load_s']:.1f} | {r['win_ms']:.1f} | {r['scan_ms']:,.0f} | "
                  f"{r['ox_ms']:.2f} | {r['win_ms'] / r['ox_ms']:,.0f}x |")


if __name__ == "__main__":
    main()
