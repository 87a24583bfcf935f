#!/usr/bin/env bash
# Reproduce the shipped checkpoint and docs/results.md: synthetic data -> every variant -> scores.
#   tools/make_model.sh            (what `make model` runs; about 1 h 40 min on 2 CPU cores: rendering
#                                   ~13 min, backbone features ~25 min, the 5 variants ~1 h)
# Environment: RSK (the rsk command), DATA, MODELS, FEATURES (folders), VIDEOS (videos of
# `--split all`: a tenth per evaluation split, the rest training), MORE (extra training videos
# per extra seed), EXTRA (how many extra training seeds: SEED+1 ... SEED+EXTRA, each MORE videos),
# WORKERS (rendering processes), SEED (dataset seed), PRESET (training preset). The default preset,
# shipped-synth, holds out a fixed list of 42 validation videos of seeds 0-6 (its extra.val_videos), so
# with another SEED, VIDEOS or MORE pass PRESET=shipped (15 % of the training videos, at random).
set -euo pipefail
RSK=${RSK:-.venv/bin/rsk}
DATA=${DATA:-build/synth}
MODELS=${MODELS:-build/models}
FEATURES=${FEATURES:-build/features}
VIDEOS=${VIDEOS:-60}
MORE=${MORE:-40}
EXTRA=${EXTRA:-26}
WORKERS=${WORKERS:-2}
SEED=${SEED:-0}
PRESET=${PRESET:-shipped-synth}
SHIPPED=captioner/checkpoints/rsk-seq2seq-concat-att.pt

if [ ! -d "$DATA" ]; then
  "$RSK" synth -o "$DATA" --videos "$VIDEOS" --split all --seed "$SEED" --workers "$WORKERS"
  for i in $(seq 1 "$EXTRA"); do
    "$RSK" synth -o "$DATA" --videos "$MORE" --split train --seed "$((SEED + i))" --workers "$WORKERS"
  done
fi
# examples/pour.mp4 is one of the rendered training videos (video 0 of seed 7, docs/data.md): leave
# it out, so the shipped model has never seen the video `make demo` and the docs caption.
EXAMPLE=$(grep -o '"name": *"[^"]*"' examples/pour/meta.json | head -n 1 | cut -d'"' -f4)
rm -rf "$DATA"/*/"$EXAMPLE"
rm -rf "$MODELS"
"$RSK" train "$DATA" --preset "$PRESET" --all-variants --out "$MODELS" --features "$FEATURES"
mkdir -p "$(dirname "$SHIPPED")"
cp "$MODELS/seq2seq-concat-att/best.pt" "$SHIPPED"
"$RSK" evaluate "$DATA" --all-variants "$MODELS" --features "$FEATURES" --markdown docs/results.md
ls -l "$SHIPPED"
