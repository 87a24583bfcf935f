"""Feature extraction frames/s and training clips/s: one process against several, side by side in one run.

    .venv/bin/python benchmarks/bench_train.py                   # 12 synthetic 320x240 videos; prints markdown

Features: `rsk features` (rsk.captioner.extraction.extract_dataset) with 1 and 2 worker processes,
and the in-process path `rsk train` used alone before (FeatureStore.build), every frame of every
video (PNG decoding, resizing, the shipped checkpoint's backbone efficientnet-lite0-s16 in
onnxruntime, fp16 shards written). Training: `rsk train --preset shipped` on those features for
--epochs epochs, as one process (1 torch thread, the preset's), one process with 2 threads, and
`torchrun --nproc-per-node 2` (gloo, 1 thread each); clips/s is training clips per second of the
training steps (validation and start-up not counted; each epoch's time is in the checkpoint's history).
No GPU is lent to this project's machine; on one, `--device cuda` measures the same rows there
(training on the GPU, the backbone in PyTorch on it).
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

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))
BACKBONE, STEP = "efficientnet-lite0-s16", 1


def features_rows(data: Path, work: Path, device: str) -> list[tuple[str, int, float]]:
    from rsk.captioner.backbone import load_backbone
    from rsk.captioner.extraction import extract_dataset
    from rsk.captioner.features import FeatureStore, load_labelled

    rows = []
    videos = [v.frames for v in load_labelled(data)]
    start = time.perf_counter()
    net = load_backbone(BACKBONE, runtime="torch", device="cuda") if device == "cuda" else load_backbone(BACKBONE)
    FeatureStore.build(videos, net, BACKBONE, work / "inprocess", frame_step=STEP)
    frames = sum(v.n_frames for v in videos)
    rows.append(("in-process (FeatureStore.build, what `rsk train` did alone)", frames, time.perf_counter() - start))
    for workers in (1, 2):
        run = extract_dataset(data, work / f"workers{workers}", BACKBONE, frame_step=STEP, workers=workers, device=device)
        rows.append((f"`rsk features --workers {workers}`", run.frames, run.seconds))
    # what the shipped preset reads (every 3rd frame), for the training rows
    run = extract_dataset(data, work / "every3", BACKBONE, frame_step=3, workers=2, device=device)
    rows.append(("`rsk features --workers 2 --frame-step 3` (the shipped preset's frames)", run.frames, run.seconds))
    return rows


def train_rows(data: Path, features: Path, work: Path, epochs: int, device: str) -> list[tuple[str, int, float, float]]:
    import torch

    rsk_args = ["train", str(data), "--preset", "shipped", "--features", str(features), "--epochs", str(epochs),
                "--device", device, "-q"]
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    runs = {"1 process, 1 thread": ([sys.executable, "-m", "rsk.cli"], []),
            "1 process, 2 threads": ([sys.executable, "-m", "rsk.cli"], ["--threads", "2"]),
            "`torchrun --nproc-per-node 2`, 1 thread each": (
                [torchrun, "--nproc-per-node", "2", "--master-port", "29555", "-m", "rsk.cli"], [])}
    rows = []
    for name, (launcher, extra) in runs.items():
        out = work / name.replace(" ", "_").replace("`", "").replace(",", "")
        start = time.perf_counter()
        proc = subprocess.run([*launcher, *rsk_args, "--out", str(out), *extra], capture_output=True, text=True,
                              cwd=ROOT, env=dict(os.environ, OMP_NUM_THREADS="1"))
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise SystemExit(f"{name} failed:\n{proc.stderr}")
        info = torch.load(out / "last.pt", weights_only=True)["info"]
        seconds = sum(h["seconds"] for h in info["history"])
        rows.append((name, info["train_clips"] * len(info["history"]), seconds, wall))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=12)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    args = parser.parse_args(argv)
    from rsk.captioner.synth import write_dataset

    data = ROOT / "build" / "bench" / f"train_{args.videos}"
    if not data.is_dir():
        write_dataset(data, videos=args.videos, split="train", width=320, height=240, workers=2)
    work = Path(tempfile.mkdtemp(prefix="rsk-bench-train-"))
    load = os.getloadavg()[0]
    feats = features_rows(data, work, args.device)
    trains = train_rows(data, work / "every3", work, args.epochs, args.device)
    gpu = "no GPU"
    if args.device == "cuda":
        import torch

        gpu = f"GPU {torch.cuda.get_device_name(0)}"
    print(f"{os.cpu_count()} CPU cores, {gpu}, --device {args.device}; load average (1 min) {load:.2f} before, {os.getloadavg()[0]:.2f} after; "
          f"{args.videos} synthetic videos at 320x240 (PNG frame folders)")
    print()
    print(f"| feature extraction ({BACKBONE}, every frame) | frames | seconds | frames/s |")
    print("| --- | ---: | ---: | ---: |")
    for name, frames, secs in feats:
        print(f"| {name} | {frames} | {secs:.1f} | {frames / secs:.1f} |")
    print()
    print(f"| training, preset shipped, {args.epochs} epochs | clips trained | step seconds | clips/s | wall s (with start-up) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, clips, secs, wall in trains:
        print(f"| {name} | {clips} | {secs:.1f} | {clips / secs:.1f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
