#!/usr/bin/env bash
# Fetch MediaPipe's palm detector and hand landmark model from the mediapipe 0.10.21 wheel on PyPI
# into captioner/perception/models/ (they are committed there; this reproduces them).
#   tools/fetch_hand_models.sh
set -euo pipefail
cd "$(dirname "$0")/.."
dest=captioner/perception/models
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --no-deps --only-binary :all: --python-version 3.11 --platform manylinux_2_28_x86_64 \
  -d "$tmp" mediapipe==0.10.21 >/dev/null
wheel=$(ls "$tmp"/mediapipe-0.10.21-*.whl)
unzip -o -j -q "$wheel" mediapipe/modules/palm_detection/palm_detection_full.tflite \
  mediapipe/modules/hand_landmark/hand_landmark_full.tflite mediapipe-0.10.21.dist-info/LICENSE -d "$tmp/x"
cp "$tmp/x/palm_detection_full.tflite" "$tmp/x/hand_landmark_full.tflite" "$dest/"
cp "$tmp/x/LICENSE" "$dest/LICENSE-mediapipe"
(cd "$dest" && sha256sum -c <<'SUMS'
1b14e9422c6ad006cde6581a46c8b90dd573c07ab7f3934b5589e7cea3f89a54  palm_detection_full.tflite
11c272b891e1a99ab034208e23937a8008388cf11ed2a9d776ed3d01d0ba00e3  hand_landmark_full.tflite
SUMS
)
