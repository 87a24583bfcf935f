"""Score the synthetic evaluation splits as `rsk caption` captions them: perception and grounding on.

    .venv/bin/python tools/evaluate_as_captioned.py DATA [--checkpoint CKPT ...] [--no-perception]

`rsk evaluate DATA` scores the model's own words from cached features. A user's `rsk caption` also
measures every clip the model finds unfamiliar and keeps the grounded sentence where its confidence
beats the model's calibrated one (docs/captioning.md, "Real cameras"); rendered objects in colours never
trained on (the `unknown` split) look unfamiliar too. This runs each evaluation video through that very
path (rsk.captioner.videos.caption_checkpoints with the ontology's grounding, as `rsk evaluate --real`
does), labels each clip by the segment holding its last frame, and prints BLEU-4 per split with the
share of clips whose words came from perception.
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

from rsk.captioner.evaluate import score_captions
from rsk.captioner.features import load_labelled
from rsk.captioner.videos import caption_checkpoints, checkpoint_paths
from rsk.kb.ontology.grounding import ground_clips, object_synsets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("--checkpoint", type=Path, action="append", default=[])
    parser.add_argument("--no-perception", action="store_true")
    args = parser.parse_args()
    videos = [v for v in load_labelled(args.data) if v.split != "train"]
    source_of = {str(v.record.source): v for v in videos}
    runs = caption_checkpoints([Path(s) for s in source_of], checkpoint_paths(args.checkpoint), tail=False,
                               perception=None if args.no_perception else object_synsets(), name_clips=ground_clips)
    for run in runs:
        refs, hyps, split_of, grounded = {}, {}, {}, defaultdict(list)
        for clip in run.clips:
            v = source_of[clip.video]
            text = v.caption_at(clip.end_frame)
            if text is None:
                continue
            key = f"{v.key}:{clip.start_frame}"
            refs[key], hyps[key], split_of[key] = [text], clip.text, v.split
            grounded[v.split].append(clip.grounded)
        print(f"== {run.name}")
        for split in sorted(set(split_of.values())) + ["all"]:
            keys = [k for k in refs if split == "all" or split_of[k] == split]
            scores = score_captions({k: refs[k] for k in keys}, {k: hyps[k] for k in keys}, meteor=False)
            share = [g for s, gs in grounded.items() if split in ("all", s) for g in gs]
            exact = sum(hyps[k] == refs[k][0] for k in keys) / len(keys)
            print(f"{split:8s} clips {len(keys):4d}  BLEU-4 {scores['BLEU-4']:.3f}  exact {exact:.3f}  "
                  f"words from perception {sum(share) / len(share):.3f}")


if __name__ == "__main__":
    main()
