"""Benchmark the dynamic graph: ingest rate, and time-windowed queries as the stream grows.

    .venv/bin/python benchmarks/bench_dynamic_graph.py [--hours 1 6 24] [--rdflib-clips 1200 3600] [--repeat 3]

First the ingest rate: add_clip through the on-disk store's clip log (the default) and through
one transaction per clip, beside pyoxigraph's own floors for the same bodies, each timed until
every clip is queryable. Then a day-long stream (a clip every 0.5 s at 30 fps: 172,800 clips)
through DynamicGraph.add_clip into an embedded on-disk store in a temporary directory (not
kept), the real path throughout. At 1 h, 6 h and 24 h of stream it measures the median
`--between` query over a 10 s window (time index -> VALUES ?g) and the same question as a
FILTER scan; then cold read-only readers of the finished store; then rdflib's in-memory store
at the sizes it can hold. Prints markdown tables.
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

from rsk.kb.graph.dynamic_graph import DynamicGraph
from rsk.kb.graph.sources import serialize, sparql
from rsk.kb.graph.store import open_store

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


def bench_oxigraph(hours: list[float], reps: int, optimize: bool = False) -> list[dict]:
    rng = random.Random(1)
    tmp = Path(tempfile.mkdtemp(prefix="rsk-bench-"))
    rows = []
    try:
        store = open_store(tmp / "store")  # the default: the clip log, loaded in the background
        dg = DynamicGraph(store, base="urn:rsk:run:bench/")
        done = 0
        for h in sorted(hours):
            clips = int(h * 3600 * FPS / STRIDE)
            t = time.perf_counter()
            add_clips(dg, done, clips, rng)
            store.sync()  # every clip in RocksDB, queryable by any reader: part of the ingest time
            ingest = (clips - done) / (time.perf_counter() - t)
            if optimize:
                store.optimize()
            done = clips
            store._index = None  # rebuild the index as a fresh reader would
            t = time.perf_counter()
            store.index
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
            reader = open_store(tmp / "store", read_only=True)
            index = reader.index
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
        index = dg.store.index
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


def bench_ingest(clips: int) -> list[tuple[str, float]]:
    """add_clip through the clip log and through one transaction per clip, beside the store's
    own floors for the very same TriG bodies; every rate counts until the clips are queryable."""
    from concurrent.futures import ThreadPoolExecutor

    add_clips(DynamicGraph(None), 0, 3 * len(CAPTIONS), random.Random(0))  # load the ontology once
    tmp = Path(tempfile.mkdtemp(prefix="rsk-ingest-"))
    rates = []
    try:
        for name, log in (("log", True), ("txn", False)):
            bodies: list[str] = []  # the log run's bodies are the ones fed to the floors below
            store = open_store(tmp / name, durability="clip-log" if log else "transaction")
            real = store.append_clip
            store.append_clip = lambda body, span: (bodies.append(body), real(body, span))  # type: ignore[method-assign]
            dg = DynamicGraph(store, base=f"urn:rsk:run:{name}/")
            n = clips if log else clips // 4
            t = time.perf_counter()
            add_clips(dg, 0, n, random.Random(3))
            appended = time.perf_counter() - t
            store.sync()
            rates.append((name, n / (time.perf_counter() - t), n / appended))
            store.close()
            if log:
                log_bodies = bodies
        bodies = log_bodies
        raw = ox.Store(str(tmp / "raw-txn"))
        few = bodies[: clips // 4]
        t = time.perf_counter()
        for body in few:
            raw.load(body, ox.RdfFormat.TRIG)
        rates.append(("raw-txn", len(few) / (time.perf_counter() - t), float("nan")))
        raw = ox.Store(str(tmp / "raw-bulk"))
        chunks = ["".join(bodies[i:i + 4000]).encode() for i in range(0, clips, 4000)]
        t = time.perf_counter()
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(lambda c: raw.bulk_load(c, ox.RdfFormat.TRIG), chunks))
        rates.append(("raw-bulk", clips / (time.perf_counter() - t), float("nan")))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, nargs="+", default=[1, 6, 24])
    ap.add_argument("--rdflib-clips", type=int, nargs="*", default=[1200, 3600])
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--ingest-clips", type=int, default=40000)
    ap.add_argument("--repeat", type=int, default=3,
                    help="run the ingest and the day N times (fresh stores) and report the median and range: "
                         "this machine's disk makes a single run vary by 15 %%")
    ap.add_argument("--optimize", action="store_true",
                    help="compact the store (Store.optimize) after each stage before querying it")
    args = ap.parse_args()
    labels = {
        "log": "`DynamicGraph.add_clip`, on-disk store, clip log (the default)",
        "txn": "`DynamicGraph.add_clip`, on-disk store, one transaction per clip (`durability="transaction"`)",
        "raw-txn": "pyoxigraph `Store.load` of the same TriG bodies, one transaction each (floor of `txn`)",
        "raw-bulk": "pyoxigraph `Store.bulk_load` of the same bodies, 4,000 a call, 2 threads (floor of `log`)",
    }
    n = max(1, args.repeat)
    runs = [bench_ingest(args.ingest_clips) for _ in range(n)]
    print(f"## Ingest into the embedded on-disk store ({args.ingest_clips:,} clips; queryable at the end; "
          f"median of {n} runs, range)\n")
    print("| path | clips/s into the store | range | clips/s returned by add_clip |\n| --- | ---: | ---: | ---: |")
    for i, (name, _, returned) in enumerate(runs[0]):
        rates = [run[i][1] for run in runs]
        back = [run[i][2] for run in runs]
        back_s = "" if returned != returned else f"{statistics.median(back):,.0f}"
        print(f"| {labels[name]} | {statistics.median(rates):,.0f} | {min(rates):,.0f}–{max(rates):,.0f} | {back_s} |")
    print()
    days = []
    for _ in range(n):
        COLD.clear()
        days.append(bench_oxigraph(args.hours, args.reps, optimize=args.optimize))
    rows = []
    for i, row in enumerate(days[0]):
        merged = dict(row)
        for key in ("ingest", "index_ms", "win_ms", "scan_ms", "disk_mb"):
            merged[key] = statistics.median(day[i][key] for day in days)
        merged["ingest_range"] = (min(day[i]["ingest"] for day in days), max(day[i]["ingest"] for day in days))
        rows.append(merged)
    print(f"## 10 s window on the embedded store, as the stream grows (median of {n} days)\n")
    print("| stream | clips | quads | ingest clips/s (this stage) | range | index build ms (live store) | `--between` median ms | FILTER scan median ms | scan / window |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        ingest = f"{r['ingest']:,.0f}"
        lo, hi = r["ingest_range"]
        print(f"| {r['hours']:g} h | {r['clips']:,} | {r['quads']:,} | {ingest} | {lo:,.0f}–{hi:,.0f} | {r['index_ms']:,.0f} | "
              f"{r['win_ms']:.2f} | {r['scan_ms']:,.1f} | {r['scan_ms'] / r['win_ms']:,.0f}x |")
    print("\n## A finished store opened cold (read-only), as each `rsk sparql STORE --between` call does (last day)\n")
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
