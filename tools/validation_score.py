"""The selection rule of docs/training.md: score checkpoints on their own held-out validation videos.

    .venv/bin/python tools/validation_score.py DATA CKPT [CKPT ...] [--features DIR]

For each checkpoint, on the validation videos its training held out (`info["val_videos"]`, never an
evaluation split), greedy as `rsk caption` decodes, clips of L frames every floor(L/2) labelled by
their last frame: BLEU-4 and the pointing game (1) as the videos are, (2) played 2x slower (each clip
ends on the same frame and repeats frames, as an operator who slows down), (3) recoloured (every
video in one new look: every hue turned, saturation and brightness scaled, as `extra.recolour_share`
makes training copies; a stand-in for looks never trained on, never the `unknown` split).
S = the mean over the three of BLEU-4 + pointing. Prints one line per checkpoint, and the JSON.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from rsk.captioner.evaluate import attention_peak, point_hits, score_captions
from rsk.captioner.features import clip_box, dataset_features, load_labelled, recoloured, sample_clips
from rsk.captioner.model import load_checkpoint

SEED = 0  # the look of the recoloured validation copies


def rows(length: int, step: int, start: int, end: int, slow: float) -> list[int]:
    """Stored rows of a clip read every `step` rows, `slow` times slower, ending on the same row."""
    first, last = start // step, end // step
    count = len(range(first, last + 1, 1))
    if slow <= 1:
        return list(range(first, last + 1))
    return [last - int((count - 1 - j) / slow + 0.5) for j in range(count)]


def score(model, store, videos, slow: float) -> tuple[float, float]:
    hyps, refs, hits = {}, {}, []
    stride, length = model.frame_stride, model.clip_len
    for v in videos:
        boxes = v.target_boxes()
        clips = list(sample_clips(v, length, max(1, length // 2)))
        feats = []
        for s, e, _ in clips:
            frames = store.video(v.key)
            picked = rows(length, store.frame_step, s, e, slow)[:: stride // store.frame_step]
            feats.append(np.asarray(frames[picked], np.float32))
        for b in range(0, len(clips), 64):
            chunk = clips[b : b + 64]
            caps = model.caption_batch(np.stack(feats[b : b + 64]), [(s, e) for s, e, _ in chunk], sampled=True)
            for (s, e, text), cap in zip(chunk, caps):
                key = f"{v.key}:{s}"
                hyps[key], refs[key] = cap.text, [text]
                box = clip_box(boxes, s, e, stride)
                if box is not None and cap.attention is not None:
                    hits.append(point_hits(attention_peak(cap.attention, v.frame_size), box))
    bleu = score_captions(refs, hyps, meteor=False)["BLEU-4"]
    return float(bleu), float(np.mean(hits)) if hits else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--features", type=Path, default=None, help="feature store folder (as rsk train --features)")
    args = parser.parse_args()
    out = {}
    for path in args.checkpoints:
        model = load_checkpoint(path)
        val = set(model.info.get("val_videos", []))
        videos = [v for v in load_labelled(args.data) if v.key in val]
        if not videos:
            sys.exit(f"{path}: none of its validation videos are in {args.data}")
        copies = [dataclasses.replace(v, key=f.key, frames=f)
                  for v in videos for f in [recoloured(v.frames, 1, SEED)]]
        store = dataset_features(videos + copies, model.backbone["name"], model.frame_stride, args.data, args.features,
                                 threads=2, progress=True)
        result = {"as is": score(model, store, videos, 1.0), "2x slower": score(model, store, videos, 2.0),
                  "recoloured": score(model, store, copies, 1.0)}
        s = float(np.mean([b + p for b, p in result.values()]))
        out[str(path)] = {"S": s, **{k: {"BLEU-4": b, "pointing": p} for k, (b, p) in result.items()}}
        print(f"{path}: S = {s:.3f}  " + "  ".join(f"{k}: {b:.3f} + {p:.3f}" for k, (b, p) in result.items()))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
