"""Give a trained checkpoint what `rsk train` now measures at the end of training: the familiarity
statistics of its held-out validation clips and the sentence-confidence calibration, both on its own
validation videos (synthetic, never trained on) and their recoloured copies. Real clips are never used.

    .venv/bin/python tools/measure_checkpoint.py CHECKPOINT.pt DATASET [--features DIR]

For a checkpoint trained before these measurements existed (the shipped one was); a checkpoint from
today's `rsk train` has them already. Rewrites CHECKPOINT.pt in place (atomically) and its ONNX form
beside it (CHECKPOINT.onnx.zip), and prints what it measured. DATASET is the `rsk synth` root the
checkpoint was trained on: its `info["val_videos"]` must all be there (the same seeds render the same
bytes), else the tool stops with the first missing one.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--features", type=Path, default=None, help="feature store folder (default: rsk's cache)")
    args = parser.parse_args(argv)

    from rsk.captioner.familiarity import validation_statistics, whitened_energy
    from rsk.captioner.features import dataset_features, load_labelled, recoloured, sample_clips
    from rsk.captioner.model import read_checkpoint, save_checkpoint
    from rsk.captioner.train import ClipRecord, calibrate_checkpoint

    ckpt = read_checkpoint(args.checkpoint)
    info, cfg = ckpt["info"], ckpt["train_config"]
    held = list(info.get("val_videos") or [])
    if not held:
        sys.exit(f"{args.checkpoint}: the checkpoint names no validation videos; retrain it with rsk train")
    videos = {v.key: v for v in load_labelled(args.dataset)}
    missing = [k for k in held if k not in videos]
    if missing:
        sys.exit(f"{args.dataset}: validation video {missing[0]} of the checkpoint is not in the dataset; "
                 "render the dataset the checkpoint was trained on (tools/make_model.sh)")
    val = [videos[k] for k in held]
    stride, length = int(cfg["frame_stride"]), int(cfg["clip_len"])
    step = int(cfg.get("clip_step") or length // 2)
    backbone = ckpt["backbone"]["name"]
    store = dataset_features(val, backbone, stride, args.dataset, args.features, threads=2, progress=True)
    clips = [ClipRecord(v.key, s, e, text, split="val") for v in val for s, e, text in sample_clips(v, length, step)]

    # familiarity: the whitened energy of each validation clip, whitened by the frozen PCA layer `proj`
    weight = ckpt["state_dict"]["proj.weight"].float().numpy()
    bias = ckpt["state_dict"]["proj.bias"].float().numpy()
    scores = [whitened_energy(np.asarray(store.clip(c.video, c.start, c.end, stride), np.float32), weight, bias)
              for c in clips]
    info["familiarity"] = validation_statistics(scores, weight, bias)
    save_checkpoint(args.checkpoint, ckpt)

    seed = int(cfg.get("seed", 0))
    copies = [dataclasses.replace(v, key=f.key, frames=f) for v in val for f in [recoloured(v.frames, 1, seed)]]
    again = dataset_features(copies, backbone, stride, args.dataset, args.features, threads=2, progress=True)
    calibration = calibrate_checkpoint(args.checkpoint, store, clips, again)
    fam = {k: v for k, v in info["familiarity"].items() if k not in ("weight", "bias")}
    print(json.dumps({"checkpoint": str(args.checkpoint), "validation_videos": len(val), "clips": len(clips),
                      "familiarity": fam, "calibration": calibration}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
