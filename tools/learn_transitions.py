"""Writes kb/episodes/transitions.json: how often each step follows each step, learned from training annotations.

    .venv/bin/rsk synth build/train-ann --videos 160 --split train --size 96x72 --emit mp4
    .venv/bin/python tools/learn_transitions.py build/train-ann      # training videos only

Reads the RS-RGBD `semantics/command.txt` of every training video under DATA (videos whose path says
`eval` are skipped, as the dataset's own convention has it), so the real RS-RGBD training set works too.
The grammar itself (which step may follow which) is the ontology's; this table only weighs it.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "kb" / "episodes" / "transitions.json"


def main(argv: list[str]) -> int:
    from rsk.captioner.datasets import load_rsrgbd
    from rsk.kb.episodes.decoder import learn_transitions

    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    videos = load_rsrgbd(argv[0], split_filter="train")
    if not videos:
        print(f"{argv[0]}: no training videos", file=sys.stderr)
        return 3
    sequences = [[(s / v.fps, (e + 1) / v.fps, text) for s, e, text in v.segments] for v in videos]
    table = learn_transitions(sequences, agents=[v.manipulators or None for v in videos], source=f"semantics/command.txt of {len(videos)} training videos "
                              f"(`rsk synth --split train`, seeds {sorted({v.name.split('_')[-2] for v in videos})})")
    OUT.write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {OUT.relative_to(ROOT)} from {len(videos)} videos")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
