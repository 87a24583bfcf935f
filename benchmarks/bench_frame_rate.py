"""Slower cameras: the synthetic evaluation videos played at half and a third of their rate, captioned.

    .venv/bin/rsk synth build/eval --videos 10 --split stream --emit mp4     # as bench_episodes.py
    .venv/bin/rsk synth build/eval --videos 10 --split complex --emit mp4
    .venv/bin/python benchmarks/bench_frame_rate.py build/eval [--baseline OLD_TREE --baseline-name NAME]

Each 30 fps evaluation video is also written at 15 and 10 fps by keeping every 2nd or 3rd frame (what a
slower camera films of the same scene; in a temporary folder), and every copy is captioned by `rsk
caption VIDEO --emit jsonl` as a user would (the whole process; perception on, as by default). A clip
is scored, as in `rsk evaluate`, by the segment of the ground truth that holds its last frame's time:
its caption must equal that segment's command. `--baseline TREE` captions the same copies with another
checkout's code (bench_startup.py's shim), so the table shows what the clip sampler's frame-rate rule
(rsk.captioner.captions.Captioner.window_for / steps_for) changes: before it, a 15 fps clip of 30
frames spanned 2 s.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _eval_data import evaluation_videos  # noqa: E402  build/eval, rendered on first use
from bench_startup import LAUNCH, compiled, shim  # noqa: E402  another tree's code, run as `rsk`


def slowed(src: Path, dst: Path, keep_every: int) -> float:
    """Every `keep_every`-th frame of src written to dst at its rate / keep_every; returns that rate."""
    import cv2

    cap = cv2.VideoCapture(str(src))
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    writer = cv2.VideoWriter(str(dst), cv2.VideoWriter_fourcc(*"mp4v"), fps / keep_every, size)
    i = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        if i % keep_every == 0:
            writer.write(frame)
        i += 1
    writer.release()
    return fps / keep_every


def caption(video: Path, out: Path, tree: str | None) -> list[dict]:
    words = ["caption", str(video), "--emit", "jsonl", "-o", str(out), "--no-progress"]
    argv = [str(Path(sys.executable).with_name("rsk")), *words] if tree is None else \
        [sys.executable, "-c", LAUNCH, tree, *words]
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    return [json.loads(line) for line in out.read_text().splitlines() if line.strip()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path, nargs="?", default=None,
                    help="an `rsk synth` root with the stream and complex evaluation videos (default build/eval, rendered if empty)")
    ap.add_argument("--splits", nargs="+", default=["stream", "complex"])
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout to caption the same copies with")
    ap.add_argument("--baseline-name", default="baseline")
    args = ap.parse_args()
    args.data = evaluation_videos(args.data)

    from rsk.captioner.datasets import load_rsrgbd

    work = Path(tempfile.mkdtemp(prefix="rsk-bench-rate-"))
    trees: dict[str, str | None] = {"this tree": None}
    if args.baseline is not None:
        compiled(args.baseline.resolve())
        trees[args.baseline_name] = str(shim(args.baseline.resolve(), work))
    totals: Counter = Counter()
    for split in args.splits:
        for v in load_rsrgbd(args.data, split_filter=split):
            segments = [(s / v.fps, (e + 1) / v.fps, text) for s, e, text in v.segments]
            for keep in (1, 2, 3):
                video = Path(v.source) if keep == 1 else work / f"{v.name}-{keep}.mp4"
                if keep > 1:
                    slowed(Path(v.source), video, keep)
                for name, tree in trees.items():
                    for r in caption(video, work / "out.jsonl", tree):
                        truth = next((text for a, b, text in segments if a <= r["end"] + 1e-6 < b), None)
                        if truth is None:
                            continue
                        totals[(keep, name, "clips")] += 1
                        totals[(keep, name, "right")] += r["caption"] == truth
    print("| camera | code | clips | clip accuracy |")
    print("|---|---|---:|---:|")
    for keep, rate in ((1, "30 fps (as rendered)"), (2, "15 fps (every 2nd frame)"), (3, "10 fps (every 3rd frame)")):
        for name in trees:
            n = totals[(keep, name, "clips")]
            print(f"| {rate} | {name} | {n} | {totals[(keep, name, 'right')] / max(n, 1):.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
