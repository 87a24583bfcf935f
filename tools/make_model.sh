#!/usr/bin/env bash
# Reproduce the shipped checkpoint and docs/results.md: synthetic data -> every variant -> scores.
#   tools/make_model.sh            (what `make model` runs; about 75 min on 2 shared CPU cores)
# Environment: RSK (the rsk command), DATA, MODELS, FEATURES (folders), VIDEOS (videos of
# `--split all`: a tenth per evaluation split, the rest training), MORE (extra training videos
# per extra seed), EXTRA (how many extra training seeds: SEED+1 ... SEED+EXTRA, each MORE videos),
# WORKERS (rendering processes), SEED (dataset seed).
set -euo pipefail
RSK=${RSK:-.venv/bin/rsk}
DATA=${DATA:-build/synth}
MODELS=${MODELS:-build/models}
FEATURES=${FEATURES:-build/features}
VIDEOS=${VIDEOS:-60}
MORE=${MORE:-40}
EXTRA=${EXTRA:-6}
WORKERS=${WORKERS:-2}
SEED=${SEED:-0}
SHIPPED=captioner/checkpoints/rsk-seq2seq-concat-att.pt

if [ ! -d "$DATA" ]; then
  "$RSK" synth "$DATA" --videos "$VIDEOS" --split all --seed "$SEED" --workers "$WORKERS"
  for i in $(seq 1 "$EXTRA"); do
    "$RSK" synth "$DATA" --videos "$MORE" --split train --seed "$((SEED + i))" --workers "$WORKERS"
  done
fi
rm -rf "$MODELS"
"$RSK" train "$DATA" --preset shipped --all-variants --out "$MODELS" --features "$FEATURES"
mkdir -p "$(dirname "$SHIPPED")"
cp "$MODELS/seq2seq-concat-att/best.pt" "$SHIPPED"
"$RSK" evaluate "$DATA" --all-variants "$MODELS" --features "$FEATURES" --markdown docs/results.md
ls -l "$SHIPPED"
