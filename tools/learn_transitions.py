"""Writes a transition table: how often each step follows each step, learned from annotated runs.

    .venv/bin/rsk synth build/train-ann --videos 160 --split train --size 96x72 --emit mp4
    .venv/bin/python tools/learn_transitions.py build/train-ann      # the bundled kb/episodes/transitions.json
    .venv/bin/python tools/learn_transitions.py my-labels.jsonl -o my-tasks.json   # your own tasks
    rsk episodes run.trig --transitions my-tasks.json

DATA is either an RS-RGBD dataset root, whose training videos' `semantics/command.txt` are read (videos
whose path says `eval` are skipped, as the dataset's own convention has it; the real RS-RGBD training set
works too), or a labels file in the format `rsk evaluate --real` reads (JSON lines: clip, segments with
from_s, to_s, command): hand labels of your own robot's runs. Without -o the bundled table is rewritten
(what `make model`'s data gives); with -o FILE the table goes to FILE, for `rsk episodes --transitions`.
The grammar itself (which step may follow which) is the ontology's; this table only weighs it.
Exit codes: 0 written, 2 usage, 3 nothing to learn from (no training videos, a bad labels file).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "kb" / "episodes" / "transitions.json"


def sequences_of(data: Path) -> tuple[list[list[tuple[float, float, str]]], list, str]:
    """(each run's time-ordered (start s, end s, command), each run's agents or None, where they came from)."""
    if data.is_file() and data.suffix == ".jsonl":
        from rsk.kb.evaluation.judge import read_labels

        videos = read_labels(data)
        runs = [[(s.from_s, s.to_s, s.command) for s in v.segments] for v in videos]
        return runs, [None] * len(runs), f"hand labels of {len(runs)} runs ({data.name})"
    from rsk.captioner.datasets import load_rsrgbd

    videos = load_rsrgbd(data, split_filter="train")
    runs = [[(s / v.fps, (e + 1) / v.fps, text) for s, e, text in v.segments] for v in videos]
    seeds = sorted({v.name.split('_')[-2] for v in videos})
    return runs, [v.manipulators or None for v in videos], \
        f"semantics/command.txt of {len(videos)} training videos (`rsk synth --split train`, seeds {seeds})"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog="DATA: an RS-RGBD root or a labels .jsonl")
    ap.add_argument("data", type=Path)
    ap.add_argument("-o", "--out", type=Path, default=None, help="write the table here (default: the bundled one)")
    args = ap.parse_args(argv)

    from rsk.errors import RskError
    from rsk.kb.episodes.decoder import learn_transitions

    if not args.data.exists():
        print(f"{args.data}: no such dataset folder or labels file", file=sys.stderr)
        return 3
    try:
        runs, agents, source = sequences_of(args.data)
    except RskError as exc:
        print(f"{exc}", file=sys.stderr)
        return 3
    if not runs:
        print(f"{args.data}: no annotated runs to learn from", file=sys.stderr)
        return 3
    table = learn_transitions(runs, agents=agents, source=source)
    out = args.out or OUT
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(table, indent=1) + "\n")
    tmp.replace(out)  # atomic: an earlier table is never left half written
    shown = out.relative_to(ROOT) if out.resolve().is_relative_to(ROOT) else out
    print(f"wrote {shown} from {len(runs)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
