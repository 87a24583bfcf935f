"""`rsk ask` measured: generated questions of every form answered exactly, and latency on a day-long store.

    .venv/bin/python benchmarks/bench_ask.py build/eval --captions build/captions          # exactness
    .venv/bin/python benchmarks/bench_ask.py build/eval --captions build/captions --hours 24 # + latency

Exactness: the clips of every evaluation video (captions of the shipped model, as bench_episodes.py makes
them) are smoothed into steps; questions of every form are generated from those steps, each with its answer
computed here in Python from the steps (not by SPARQL), then asked through rsk.kb.episodes.question.ask.
Latency: the videos' clips laid end to end on one clock until the stream is --hours long, written by
DynamicGraph.add_clip into an on-disk store, smoothed and written back (rsk episodes --write does the
same), then a sample of the generated questions asked against it, each timed.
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


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", type=Path)
    ap.add_argument("--captions", type=Path, default=Path("build/captions"))
    ap.add_argument("--splits", nargs="+", default=["stream", "complex"])
    ap.add_argument("--hours", type=float, default=None)
    ap.add_argument("--questions", type=int, default=300, help="questions timed on the day store")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from rsk.captioner.datasets import load_rsrgbd
    from rsk.kb.episodes.grammar import TaskGrammar
    from rsk.kb.episodes.question import ask

    grammar = TaskGrammar.load()
    videos = [v for s in args.splits for v in load_rsrgbd(args.data, split_filter=s)]
    rng = random.Random(args.seed)
    if args.hours is None:
        per_form, ok, failures = Counter(), Counter(), []
        for store, eps in build_store(videos, args.captions, grammar, None, None):
            for form, text, expected in generate(eps[0], rng):
                answer = ask(store, text)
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
        for f in failures[:15]:
            print("FAIL", f, file=sys.stderr)
        return 0
    with tempfile.TemporaryDirectory(prefix="rsk-ask-day-") as tmp:
        [(store, eps)] = build_store(videos, args.captions, grammar, args.hours, Path(tmp) / "day")
        questions = generate(eps[0], rng, per_form=40)
        rng.shuffle(questions)
        questions = questions[: args.questions]
        ask(store, questions[0][1])  # the step index, built once per store object
        times = Counter()
        lat: dict[str, list[float]] = {}
        for form, text, _ in questions:
            t = time.perf_counter()
            ask(store, text)
            lat.setdefault(form, []).append(time.perf_counter() - t)
        everything = sorted(x for v in lat.values() for x in v)
        p95 = everything[int(0.95 * (len(everything) - 1))]
        print(f"| form | questions | median ms | p95 ms |")
        print("|---|---|---|---|")
        for form, xs in sorted(lat.items()):
            xs.sort()
            print(f"| {form} | {len(xs)} | {statistics.median(xs) * 1000:.1f} | {xs[int(0.95 * (len(xs) - 1))] * 1000:.1f} |")
        print(f"| all | {len(everything)} | {statistics.median(everything) * 1000:.1f} | {p95 * 1000:.1f} |")
        store.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
