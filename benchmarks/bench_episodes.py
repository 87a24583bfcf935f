"""Episodes on the synthetic evaluation splits: step boundaries, step vs clip accuracy, next step, SHACL.

    .venv/bin/rsk synth build/eval --videos 10 --split stream --emit mp4
    .venv/bin/rsk synth build/eval --videos 10 --split complex --emit mp4
    .venv/bin/python benchmarks/bench_episodes.py build/eval --captions build/captions

Each video is captioned with the shipped model by `rsk caption VIDEO --emit jsonl` (cached in
--captions), recorded into an in-memory dynamic graph, smoothed by `rsk.kb.episodes` and compared with
the video's ground truth (RS-RGBD `semantics/command.txt`). A clip's truth is the segment holding its
last frame, as in `rsk evaluate`; clips ending in unannotated frames are not scored. Prints markdown, and
the captioner's lag at segment starts (how rsk.kb.episodes.decoder.LAG was measured, on a development
render: `rsk synth build/dev --videos 8 --split stream --seed 1 --emit mp4`, the same for complex, then
this script on build/dev --captions build/captions-dev).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _eval_data import evaluation_videos  # noqa: E402  build/eval, rendered on first use


def caption(video, out: Path, extra: tuple[str, ...] = ()) -> list[dict]:
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([str(ROOT / ".venv/bin/rsk"), "caption", str(video.source), "--emit", "jsonl", "-o", str(out),
                        "--no-progress", "--base", f"urn:rsk:run:{video.name}/", *extra], check=True)
    return [json.loads(line) for line in out.read_text().splitlines() if line.strip()]


def gt_steps(segments, grammar):
    from rsk.kb.episodes.decoder import Step, observation, with_poured

    steps = []
    for i, (a, b, text) in enumerate(segments):
        key = observation(text, a, b).key
        steps.append(Step(key, i, i, a, b, 1.0))
    return with_poured(steps)


def step_key(key) -> tuple:
    """What the next-step score compares: who, which action, on which container."""
    return (key.agent, key.action, key.obj) if key is not None else None


def majority_baseline(grammar):
    """The most frequent next action after each action in the training table (agent changes included)."""
    table: dict[str, Counter] = {}
    for phase, row in grammar.counts.items():
        here = grammar._action_of(phase)
        for nxt, n in row.items():
            other = nxt.startswith("other:")
            table.setdefault(here, Counter())[(other, grammar._action_of(nxt.removeprefix("other:")))] += n
    return {a: c.most_common(1)[0][0] for a, c in table.items()}


def baseline_next(key, majority, agents):
    if key is None or key.action not in majority:
        return None
    other, action = majority[key.action]
    agent = key.agent
    if other:
        agent = next((a for a in agents if a != key.agent), None)
    obj = key.obj if action not in ("empty_move", "none") and not other else None
    return (agent, action, obj)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", type=Path, nargs="?", default=None,
                    help="the stream and complex evaluation videos (default build/eval, rendered if empty)")
    ap.add_argument("--captions", type=Path, default=Path("build/captions"))
    ap.add_argument("--splits", nargs="+", default=["stream", "complex"])
    ap.add_argument("--tolerance", type=float, default=0.5)
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--no-perception", action="store_true",
                    help="caption with `rsk caption --no-perception` (the model's own words on every clip); "
                         "give its own --captions folder")
    ap.add_argument("--agents-from-scene", action="store_true",
                    help="declare each video's workcell, the manipulators its meta.json lists, as "
                         "`rsk episodes --agents` does (the scene's configuration, not its annotations)")
    args = ap.parse_args()
    args.data = evaluation_videos(args.data)

    from rsk.captioner.datasets import load_rsrgbd
    from rsk.kb.episodes.decoder import expect_next
    from rsk.kb.episodes.episode import build_episodes, layer, write_episodes
    from rsk.kb.episodes.grammar import TaskGrammar
    from rsk.kb.episodes.metrics import BoundaryScore, boundary_f1, step_boundaries, truth_boundaries
    from rsk.kb.graph.dynamic_graph import DynamicGraph
    from rsk.kb.rules.shacl import validate

    grammar = TaskGrammar.load()
    majority = majority_baseline(grammar)
    rows = []
    for split in args.splits:
        videos = load_rsrgbd(args.data, split_filter=split)
        totals = Counter()
        smooth_b, raw_b = BoundaryScore(0, 0, 0), BoundaryScore(0, 0, 0)
        for v in videos:
            recs = caption(v, args.captions / f"{v.name}.jsonl", ("--no-perception",) if args.no_perception else ())
            segs = [(s / v.fps, (e + 1) / v.fps, text) for s, e, text in v.segments]
            dg = DynamicGraph(None, base=f"urn:rsk:run:{v.name}/", fps=v.fps)
            for r in recs:
                dg.add_clip(r["caption"], r["start_frame"], r["end_frame"], v.fps, confidence=r["confidence"],
                            token_probs=r["token_probs"],
                            anticipation=[(a["action"], a["word"], a["probability"]) for a in r.get("anticipation", ())])
            workcell = v.manipulators if args.agents_from_scene else None
            smooth = build_episodes(dg.store, grammar, workcell=workcell)[0]
            raw = build_episodes(dg.store, grammar, smooth=False, causal=False)[0]
            span = (segs[0][0], segs[-1][1])
            truth = truth_boundaries(segs)
            smooth_b += boundary_f1(step_boundaries(smooth.steps, span), truth, args.tolerance)
            raw_b += boundary_f1(step_boundaries(raw.steps, span), truth, args.tolerance)
            # per clip: raw caption, smoothed step, expected next
            step_of = {}
            for i, s in enumerate(smooth.steps):
                for k in range(s.first, s.last + 1):
                    step_of[k] = s
            truth_steps = gt_steps(segs, grammar)
            agents = list(dict.fromkeys(s.key.agent for s in truth_steps))
            previous = None
            for k, (o, r) in enumerate(zip(smooth.observations, recs)):
                frame = r["end_frame"]
                g = next((i for i, (s, e, _) in enumerate(v.segments) if s <= frame <= e), None)
                if g is None:
                    previous = None
                    continue
                text = v.segments[g][2]
                # the captioner's lag (decoder.LAG): what the first clip of a segment says
                first = previous is not None and g == previous + 1
                totals["lag_first" if first else "lag_later"] += 1
                if g > 0:
                    totals["lag_first_prev" if first else "lag_later_prev"] += r["caption"] == v.segments[g - 1][2]
                totals["lag_first_own" if first else "lag_later_own"] += r["caption"] == text
                previous = g
                totals["clips"] += 1
                totals["clip_ok"] += r["caption"] == text
                totals["step_ok"] += step_of[k].key.sentence == text
                # the next step after the truth's current one (merged segments are one step already)
                gi = next(i for i, s in enumerate(truth_steps) if s.first == g)
                if gi + 1 < len(truth_steps):
                    target = step_key(truth_steps[gi + 1].key)
                    exp = smooth.clip_expected[k]
                    totals["next"] += 1
                    totals["next_ok"] += exp is not None and step_key(exp.key) == target
                    totals["next_base_ok"] += baseline_next(o.key, majority, agents) == target
            # per smoothed step: its expectation (from the steps up to it) against the truth step after
            # the one it overlaps most
            for i, st in enumerate(smooth.steps):
                overlap = [max(0.0, min(st.end, t.end) - max(st.start, t.start)) for t in truth_steps]
                gi = max(range(len(truth_steps)), key=overlap.__getitem__) if truth_steps else None
                if gi is None or overlap[gi] <= 0 or gi + 1 >= len(truth_steps):
                    continue
                exp = smooth.expected[i]
                totals["step_next"] += 1
                totals["step_next_ok"] += exp is not None and step_key(exp.key) == step_key(truth_steps[gi + 1].key)
            for i in range(len(truth_steps) - 1):
                exp = expect_next(truth_steps[: i + 1], grammar, agents, workcell)
                totals["oracle"] += 1
                totals["oracle_ok"] += exp is not None and step_key(exp.key) == step_key(truth_steps[i + 1].key)
                totals["oracle_base_ok"] += baseline_next(truth_steps[i].key, majority, agents) == step_key(truth_steps[i + 1].key)
            write_episodes(dg.store, [smooth], grammar)
            clips_v = [r for r in validate(layer(dg.store, "clips")).results if r.severity == "Violation"]
            steps_v = [r for r in validate(layer(dg.store, "steps")).results if r.severity == "Violation"]
            totals["shacl_clips"] += len(clips_v)
            totals["shacl_steps"] += len(steps_v)
            gt = DynamicGraph(None, base=f"urn:rsk:truth:{v.name}/", fps=v.fps)
            for s, e, text in v.segments:
                gt.add_clip(text, s, e, v.fps)
            totals["shacl_truth"] += sum(r.severity == "Violation" for r in validate(gt.store).results)
            if args.verbose:
                print(v.name, file=sys.stderr)
                for s in smooth.steps:
                    print(f"   {s.start:6.2f}-{s.end:6.2f} {s.key.sentence}", file=sys.stderr)
                for a, b, t in segs:
                    print(f" GT {a:6.2f}-{b:6.2f} {t}", file=sys.stderr)
        rows.append((split, len(videos), totals, smooth_b, raw_b))

    print(f"| split | videos | clips | clip accuracy (raw) | step accuracy (smoothed) | boundary F1 ±{args.tolerance:g} s "
          "smoothed (P / R) | boundary F1 raw | next step top-1 (clips) | majority baseline | next step per smoothed step "
          "| next step from true steps | baseline | SHACL violations clips → steps (truth) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    all_t, all_s, all_r = Counter(), BoundaryScore(0, 0, 0), BoundaryScore(0, 0, 0)
    for split, n, t, sb, rb in rows + [("all", None, None, None, None)]:
        if split == "all":
            n = sum(r[1] for r in rows)
            t, sb, rb = all_t, all_s, all_r
        else:
            all_t.update(t)
            all_s, all_r = all_s + sb, all_r + rb
        c = max(t["clips"], 1)
        print(f"| {split} | {n} | {t['clips']} | {t['clip_ok'] / c:.3f} | {t['step_ok'] / c:.3f} | {sb.f1:.3f} "
              f"({sb.precision:.2f} / {sb.recall:.2f}) | {rb.f1:.3f} | {t['next_ok'] / max(t['next'], 1):.3f} "
              f"({t['next']}) | {t['next_base_ok'] / max(t['next'], 1):.3f} | {t['step_next_ok'] / max(t['step_next'], 1):.3f} "
              f"({t['step_next']}) | {t['oracle_ok'] / max(t['oracle'], 1):.3f} "
              f"({t['oracle']}) | {t['oracle_base_ok'] / max(t['oracle'], 1):.3f} | {t['shacl_clips']} → {t['shacl_steps']} "
              f"({t['shacl_truth']}) |")
    f, later = max(all_t["lag_first"], 1), max(all_t["lag_later"], 1)
    print(f"\nCaptioner lag: the first clip of a segment says the segment before in {all_t['lag_first_prev'] / f:.0%} "
          f"of {all_t['lag_first']} and its own in {all_t['lag_first_own'] / f:.0%}; later clips say the one before "
          f"in {all_t['lag_later_prev'] / later:.0%} of {all_t['lag_later']} and their own in {all_t['lag_later_own'] / later:.0%}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
