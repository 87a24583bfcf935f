"""`rsk ask` measured: generated questions of every form answered exactly, and latency on a day-long store.

    .venv/bin/python benchmarks/bench_ask.py build/eval --captions build/captions          # exactness
    .venv/bin/python benchmarks/bench_ask.py build/eval --captions build/captions --hours 24 --store build/day24

Exactness: the clips of every evaluation video (captions of the shipped model, as bench_episodes.py makes
them) are smoothed into steps; questions of every form are generated from those steps, each with its answer
computed here in Python from the steps (not by SPARQL), then asked through rsk.kb.episodes.question.ask.
Latency: the videos' caption records laid end to end on one clock until the stream is --hours long, written
by DynamicGraph.add_clip (no captioner: the records are the captioner's) through the store's clip log into
an on-disk store, smoothed and written back (as `rsk episodes --write` does); then questions generated from
that day's steps are asked against it, each timed, with the number of rows (steps) it answers with.
--store keeps the day store (and reuses it when it already holds steps); the first question builds the
step index, kept beside the store, which a second reader loads (both timed apart). Each question is asked
both ways, side by side in one run: from the step table (what `rsk ask STORE` does on a store folder) and by
the SPARQL over the store (the reference path, `ask(..., fast=False)`); their rows must be equal.
"""
from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _eval_data import evaluation_videos  # noqa: E402  build/eval, rendered on first use

IN_HAND = ("grasp", "hold", "move", "pour", "release")
PAST = {"grasp": "grasped", "hold": "held", "move": "moved", "pour": "poured", "release": "released", "point": "pointed at"}


def r2(x: float) -> float:
    return round(x, 2)


def generate(ep, rng: random.Random, per_form: int = 3):
    """(form, question, expected) triples from one episode's steps."""
    from rsk.kb.episodes.episode import _key_phrase

    steps = ep.steps
    out = []
    acting = [s for s in steps if s.key.agent and s.key.action in (*IN_HAND, "point") and s.key.obj]

    def pick(items, n=per_form):
        items = list(items)
        rng.shuffle(items)
        return items[:n]

    for s in pick([s for s in acting if s.key.action == "grasp"]):
        out.append(("who", f"who grasped the {s.key.obj}?",
                    {x.key.agent for x in steps if x.key.action == "grasp" and x.key.obj == s.key.obj}))
    for agent, action in pick({(s.key.agent, s.key.action) for s in acting}):
        verb = action if action != "point" else "point at"
        exp = {(x.key.substance if action == "pour" else x.key.obj) for x in steps
               if x.key.agent == agent and x.key.action == action}
        out.append(("what", f"what did the {agent} {verb}?", exp))
    pours = [s for s in steps if s.key.action == "pour" and s.key.agent]
    for s in pick(pours):
        out.append(("what into", f"what did the {s.key.agent} pour into the {s.key.destination}?",
                    {x.key.substance for x in pours if x.key.agent == s.key.agent and x.key.destination == s.key.destination}))
        out.append(("from", f"which container did the {s.key.agent} pour {s.key.substance} from?",
                    {x.key.obj for x in pours if x.key.agent == s.key.agent and x.key.substance == s.key.substance}))
        out.append(("into", f"which container did the {s.key.agent} pour {s.key.substance} into?",
                    {x.key.destination for x in pours if x.key.agent == s.key.agent and x.key.substance == s.key.substance}))
    for s in pick(acting):
        same = [x for x in steps if x.key.agent == s.key.agent and x.key.action == s.key.action
                and (x.key.obj == s.key.obj if s.key.action != "pour" else x.key.substance == s.key.substance)]
        what = s.key.substance if s.key.action == "pour" else s.key.obj
        verb = s.key.action if s.key.action != "point" else "point at"
        out.append(("when", f"when did the {s.key.agent} {verb} the {what}?", {(r2(x.start), r2(x.end)) for x in same}))
        out.append(("how long", f"how long did the {s.key.agent} {verb} the {what}?", r2(sum(x.end - x.start for x in same))))
        out.append(("how many", f"how many times did the {s.key.agent} {verb} the {what}?", len(same)))
    for s in pick([s for s in steps if s.key.agent and s.key.action in IN_HAND and s.key.obj]):
        t = r2((s.start + s.end) / 2)
        exp = {x.key.obj for x in steps if x.start <= t <= x.end and x.key.agent == s.key.agent
               and x.key.action in IN_HAND and x.key.obj}
        out.append(("holding at", f"what was the {s.key.agent} holding at {t} s?", exp))
    for i, s in pick(list(enumerate(steps))[:-1]):
        if s.key.agent and s.key.action in (*IN_HAND, "point") and s.key.obj:
            what = s.key.substance if s.key.action == "pour" else s.key.obj
            verb = PAST[s.key.action]
            match = [j for j, x in enumerate(steps) if x.key.agent == s.key.agent and x.key.action == s.key.action
                     and (x.key.substance if s.key.action == "pour" else x.key.obj) == what]
            out.append(("after", f"what happened after the {s.key.agent} {verb} the {what}?",
                        {steps[j + 1].key.sentence for j in match if j + 1 < len(steps)}))
            out.append(("before", f"what happened before the {s.key.agent} {verb} the {what}?",
                        {steps[j - 1].key.sentence for j in match if j > 0}))
    containers = {s.key.obj for s in steps if s.key.obj} | {s.key.destination for s in steps if s.key.destination}
    for c in pick(sorted(containers)):
        told = [x for x in steps if (x.key.action == "pour" and x.key.destination == c)
                or (x.key.obj == c and x.key.action in ("hold", "move"))
                or (x.key.obj == c and x.key.substance and x.key.action not in ("pour", "point", "intend"))]
        exp = set()
        if told:
            last = max(told, key=lambda x: x.start)
            if last.key.action == "pour" and last.key.destination == c:
                exp = {last.key.substance}
            elif last.key.substance and last.key.action != "pour":
                exp = {last.key.substance}
        out.append(("contents", f"what is in the {c} now?", exp))
    if ep.expected and ep.expected[-1] is not None:
        out.append(("next", "what happens next?", {_key_phrase(ep.expected[-1].key)}))
    return out


def check(answer, form, expected) -> bool:
    if form == "when":
        return {(r2(r[1]), r2(r[2])) for r in answer.rows} == expected
    if form == "how many":
        return len(answer.rows) == expected
    if form == "how long":
        return abs(sum(r[2] - r[1] for r in answer.rows) - expected) < 0.02
    values = {v for v in answer.values if v}
    return values == expected


def build_store(videos, captions: Path, grammar, hours: float | None, path: Path | None):
    from rsk.kb.episodes.episode import build_episodes, write_episodes
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    recs = [(v, [json.loads(x) for x in (captions / f"{v.name}.jsonl").read_text().splitlines() if x.strip()])
            for v in videos]
    if hours is None:
        out = []
        for v, rs in recs:
            dg = DynamicGraph(None, base=f"urn:rsk:run:{v.name}/", fps=v.fps)
            for r in rs:
                dg.add_clip(r["caption"], r["start_frame"], r["end_frame"], v.fps, confidence=r["confidence"],
                            token_probs=r["token_probs"])
            eps = build_episodes(dg.store, grammar)
            write_episodes(dg.store, eps, grammar)
            out.append((dg.store, eps))
        return out
    dg = DynamicGraph(str(path), base="urn:rsk:run:day/", fps=30.0, knowledge=True)
    offset, limit, clips = 0, hours * 3600 * 30, 0
    t0 = time.perf_counter()
    while offset < limit:
        for v, rs in recs:
            for r in rs:
                dg.add_clip(r["caption"], r["start_frame"] + offset, r["end_frame"] + offset, 30.0,
                            confidence=r["confidence"], token_probs=r["token_probs"])
                clips += 1
            offset += rs[-1]["end_frame"] + 15
            if offset >= limit:
                break
    store = dg.store
    sync = getattr(store, "sync", None)
    if sync:
        sync()
    t1 = time.perf_counter()
    eps = build_episodes(store, grammar, causal=False)
    t2 = time.perf_counter()
    write_episodes(store, eps, grammar)
    t3 = time.perf_counter()
    print(f"day store: {clips} clips ({offset / 30 / 3600:.1f} h), {len(eps[0].steps)} steps, {len(eps[0].tasks)} tasks; "
          f"ingest {t1 - t0:.0f} s, smoothing {t2 - t1:.0f} s, writing steps {t3 - t2:.0f} s", file=sys.stderr)
    return [(store, eps)]


def day_store(videos, captions: Path, grammar, hours: float, path: Path):
    """The day store at `path` (built unless it already holds steps) and its episodes."""
    from rsk.kb.episodes.episode import build_episodes, has_steps
    from rsk.kb.graph.store import open_store

    if path.exists():
        store = open_store(str(path))
        if has_steps(store):
            t = time.perf_counter()
            eps = build_episodes(store, grammar, causal=False)  # the same smoothing the store holds
            print(f"day store: {path} reused ({len(eps[0].observations)} clips, {len(eps[0].steps)} steps; "
                  f"smoothed again in {time.perf_counter() - t:.0f} s to generate the questions)", file=sys.stderr)
            return store, eps
        store.close()
        raise SystemExit(f"{path}: exists but holds no steps; remove it to build the day store there")
    [(store, eps)] = build_store(videos, captions, grammar, hours, path)
    return store, eps


def load_average() -> str:
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


def latency(store, path: Path, questions, reference: bool = True) -> None:
    from rsk.kb.episodes.question import INDEX_CACHE, ask, question_index
    from rsk.kb.graph.store import open_store

    store.close()  # questions are asked of a reader, as `rsk ask STORE` opens it
    (path / INDEX_CACHE).unlink(missing_ok=True)
    reader = open_store(str(path), read_only=True)
    t = time.perf_counter()
    question_index(reader)  # the step index: built by the first reader and kept beside the store
    built = time.perf_counter() - t
    reader.close()
    store = open_store(str(path), read_only=True)
    t = time.perf_counter()
    question_index(store)
    loaded = time.perf_counter() - t
    size = (path / INDEX_CACHE).stat().st_size / 2**20
    print(f"step index: built in {built:.1f} s by the first reader, loaded by the next in {loaded:.1f} s "
          f"({size:.1f} MiB); load average {load_average()}", file=sys.stderr)
    lat: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    ref: dict[str, list[float]] = {}
    rows: dict[str, list[int]] = {}
    paths: Counter = Counter()
    differ = []
    for form, text, _ in questions:
        t, c = time.perf_counter(), time.process_time()
        answer = ask(store, text)  # a store folder: from the step table
        lat.setdefault(form, []).append(time.perf_counter() - t)
        cpu.setdefault(form, []).append(time.process_time() - c)
        rows.setdefault(form, []).append(len(answer.rows))
        paths[answer.path] += 1
        if reference:
            t = time.perf_counter()
            sparql = ask(store, text, fast=False)
            ref.setdefault(form, []).append(time.perf_counter() - t)
            if sparql.rows != answer.rows:
                differ.append(text)
    store.close()
    print(f"answered from the step table: {paths['index']}, by the SPARQL: {paths['sparql']}; rows different from "
          f"the SPARQL path's: {len(differ)} of {len(questions)}; load average at the end {load_average()}",
          file=sys.stderr)
    for text in differ[:10]:
        print("DIFFERENT", text, file=sys.stderr)

    def ms(xs: list[float]) -> str:
        xs = sorted(xs)
        return f"{statistics.median(xs) * 1000:.1f} | {xs[int(0.95 * (len(xs) - 1))] * 1000:.1f}"

    print("| form | questions | rows (median) | step table median ms | p95 ms | CPU median ms | CPU p95 ms |"
          + (" SPARQL median ms | p95 ms |" if reference else ""))
    print("|---|---|---|---|---|---|---|" + ("---|---|" if reference else ""))
    for form, xs in sorted(lat.items()):
        print(f"| {form} | {len(xs)} | {statistics.median(rows[form]):.0f} | {ms(xs)} | {ms(cpu[form])} |"
              + (f" {ms(ref[form])} |" if reference else ""))
    everything = [x for v in lat.values() for x in v]
    all_rows = [n for v in rows.values() for n in v]
    every_cpu = [x for v in cpu.values() for x in v]
    every_ref = [x for v in ref.values() for x in v]
    print(f"| all | {len(everything)} | {statistics.median(all_rows):.0f} | {ms(everything)} | {ms(every_cpu)} |"
          + (f" {ms(every_ref)} |" if reference else ""))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", type=Path, nargs="?", default=None,
                    help="the stream and complex evaluation videos (default build/eval, rendered if empty)")
    ap.add_argument("--captions", type=Path, default=Path("build/captions"))
    ap.add_argument("--splits", nargs="+", default=["stream", "complex"])
    ap.add_argument("--hours", type=float, default=None)
    ap.add_argument("--questions", type=int, default=300, help="questions timed on the day store")
    ap.add_argument("--store", type=Path, default=None, help="keep the day store here (reused when it holds steps)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-reference", action="store_true", help="time the step table only, not the SPARQL path too")
    args = ap.parse_args()
    args.data = evaluation_videos(args.data)

    from rsk.captioner.datasets import load_rsrgbd
    from rsk.kb.episodes.grammar import TaskGrammar
    from rsk.kb.episodes.question import ask

    grammar = TaskGrammar.load()
    videos = [v for s in args.splits for v in load_rsrgbd(args.data, split_filter=s)]
    rng = random.Random(args.seed)
    if args.hours is None:
        per_form, ok, failures, same = Counter(), Counter(), [], 0
        for store, eps in build_store(videos, args.captions, grammar, None, None):
            for form, text, expected in generate(eps[0], rng):
                answer = ask(store, text)  # a store in memory: by the SPARQL
                same += ask(store, text, fast=True).rows == answer.rows
                per_form[form] += 1
                good = check(answer, form, expected)
                ok[form] += good
                if not good:
                    failures.append((text, expected, answer.values))
        print("| form | questions | answered exactly |")
        print("|---|---|---|")
        for form in per_form:
            print(f"| {form} | {per_form[form]} | {ok[form] / per_form[form]:.3f} |")
        total = sum(per_form.values())
        print(f"| all | {total} | {sum(ok.values()) / total:.3f} |")
        print(f"step table rows equal to the SPARQL path's: {same} / {total}", file=sys.stderr)
        for f in failures[:15]:
            print("FAIL", f, file=sys.stderr)
        return 0
    with tempfile.TemporaryDirectory(prefix="rsk-ask-day-") as tmp:
        path = args.store or Path(tmp) / "day"
        store, eps = day_store(videos, args.captions, grammar, args.hours, path)
        questions = generate(eps[0], rng, per_form=40)
        rng.shuffle(questions)
        latency(store, path, questions[: args.questions], reference=not args.no_reference)
    return 0


if __name__ == "__main__":
    sys.exit(main())
