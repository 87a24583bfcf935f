"""Benchmark `rsk synth`: rendering frames/s on one core, and optionally a whole 200-video dataset.

    .venv/bin/python benchmarks/bench_synth.py                 # rendering, ~1 min
    .venv/bin/python benchmarks/bench_synth.py --dataset 200   # + `rsk synth` of 200 videos, 2 workers

Prints a markdown table.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

cv2.setNumThreads(1)

from rsk.captioner.synth import Renderer, plan_video  # noqa: E402
from rsk.captioner.synth.tasks import SPLITS  # noqa: E402


def render_rate(width: int, height: int, per_split: int, encode: str | None) -> tuple[float, int]:
    """Frames per second of one process on one core, over `per_split` videos of every split."""
    frames = 0
    busy = 0.0
    params = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
    tmp = Path(tempfile.mkdtemp(prefix="rsk-bench-synth-"))
    for split in SPLITS:
        for i in range(per_split):
            plan = plan_video(split, i, 0, width, height)
            t0 = time.process_time()  # CPU time of this process: fair on a shared machine
            writer = None
            if encode == "mp4":
                writer = cv2.VideoWriter(str(tmp / "v.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (width, height))
            for img, _ in Renderer(plan).frames():
                if encode == "png":
                    cv2.imencode(".png", img, params)
                elif writer is not None:
                    writer.write(img)
                frames += 1
            if writer is not None:
                writer.release()
            busy += time.process_time() - t0
    shutil.rmtree(tmp)
    return frames / busy, frames


def dataset(videos: int, workers: int) -> tuple[float, int]:
    out = Path(tempfile.mkdtemp(prefix="rsk-bench-synth-"))
    rsk = Path(sys.executable).with_name("rsk")
    t0 = time.perf_counter()
    subprocess.run([str(rsk), "synth", str(out / "d"), "--videos", str(videos), "--split", "all", "--workers",
                    str(workers)], check=True, stderr=subprocess.DEVNULL)
    took = time.perf_counter() - t0
    n = sum(1 for _ in (out / "d").rglob("*_rgb.png"))
    shutil.rmtree(out)
    return took, n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-split", type=int, default=2, help="videos of each split to render")
    ap.add_argument("--dataset", type=int, default=0, help="also time `rsk synth` of this many videos")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores\n")
    print("| what | size | frames | frames/s (one core, CPU time) |")
    print("| --- | --- | --- | --- |")
    for w, h in ((320, 240), (640, 480)):
        rate, n = render_rate(w, h, args.per_split, None)
        print(f"| render only | {w}x{h} | {n} | {rate:.0f} |")
    rate, n = render_rate(320, 240, args.per_split, "png")
    print(f"| render + PNG encode | 320x240 | {n} | {rate:.0f} |")
    rate, n = render_rate(320, 240, args.per_split, "mp4")
    print(f"| render + mp4v encode | 320x240 | {n} | {rate:.0f} |")
    if args.dataset:
        took, n = dataset(args.dataset, args.workers)
        print(f"\n| `rsk synth --videos {args.dataset} --split all --workers {args.workers}` | frames | wall s | "
              f"frames/s |\n| --- | --- | --- | --- |\n| 320x240 png | {n} | {took:.0f} | {n / took:.0f} |")


if __name__ == "__main__":
    main()
