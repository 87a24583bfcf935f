"""End-to-end `rsk caption` throughput and latency, side by side with the authors' way, in one run.

    .venv/bin/python benchmarks/bench_caption.py              # 640 x 480, 30 fps, prints a markdown table

Ours: decode -> resize to 224 -> EfficientNet-Lite0 in onnxruntime, each frame once, batches of 15 ->
seq2seq -> DynamicGraph.add_observation into an embedded on-disk store, exactly what `rsk caption
--store` runs (`rsk.kb.graph.recorder.record_run` over `rsk.captioner.pipeline.caption_source`). The authors' way: the same decoding, sampler, model and graph
writes, but the CNN re-run in eager PyTorch over all 30 frames of every clip (their pipeline; with
torchvision absent the CNN is EfficientNet-Lite0, not their ResNet-50, which needs about 10x the
FLOPs: 4.1 vs 0.4 GFLOPs a frame).
Latency: a clip's last frame decoded -> its triples stored, with the file read at its own rate
(`--realtime`), so frames arrive as from a camera and nothing waits in a queue.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))

VOCAB = ("wam human grasp release pour hold move empty_move none from to with glass_cup centric_bowl "
         "plastic_bottle cold_water hot_water paper_cup iron_pot rice pasta_box cereal_box milk_can").split()


def make_video(path: Path, frames: int, size=(640, 480), fps: float = 30.0) -> Path:
    """A textured scene with moving objects, so the codec does real work (not flat colour)."""
    import cv2

    if path.exists():
        cap = cv2.VideoCapture(str(path))
        if int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == frames:
            return path
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    w, h = size
    background = cv2.GaussianBlur(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), (0, 0), 3)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    for i in range(frames):
        img = background.copy()
        x = int((w - 120) * (0.5 + 0.5 * np.sin(i / 25)))
        cv2.rectangle(img, (x, 150), (x + 120, 330), (40, 40, 220), -1)
        cv2.circle(img, (w - 1 - x, 360), 50, (200, 180, 30), -1)
        writer.write(img)
    writer.release()
    return path


def random_checkpoint(preset: str, work: Path) -> Path:
    """A checkpoint with random weights and a bundled preset's shapes (the authors' 6.6 frames/s was
    measured with random weights too: speed does not depend on what the weights learned)."""
    from rsk.captioner.config import load_preset
    from rsk.captioner.model import Seq2Seq, checkpoint_dict, save_checkpoint
    from rsk.captioner.vocab import Vocabulary

    vocab = Vocabulary(sorted(set(VOCAB)))
    model_cfg, train_cfg = load_preset(preset)
    model_cfg.vocab_size = len(vocab)
    out = work / f"{preset}_random.pt"
    save_checkpoint(out, checkpoint_dict(Seq2Seq(model_cfg), vocab, train_cfg,
                                         {"name": "efficientnet-lite0", "feature_shape": [1280, 7, 7]}))
    return out


def checkpoints_for_bench(work: Path) -> dict[str, tuple[Path, str]]:
    """The paper-sized model (every frame of a clip, hidden 512) and the shipped one (or, until it
    exists, the shipped preset with random weights)."""
    from rsk.captioner.model import default_checkpoint, load_checkpoint

    out = {"paper": (random_checkpoint("paper", work), "paper preset, random weights: hidden 512, all 30 frames")}
    shipped = default_checkpoint()
    if shipped.is_file():
        backbone = load_checkpoint(shipped).backbone.get("name", "efficientnet-lite0")
        out["shipped"] = (shipped, f"shipped checkpoint {shipped.name} ({backbone})")
    else:
        out["shipped"] = (random_checkpoint("shipped", work), "shipped preset, random weights (no shipped checkpoint yet)")
    return out


def ours(video: Path, checkpoint: Path, store: Path, realtime: bool = False):
    from rsk.captioner.pipeline import caption_source
    from rsk.kb.graph.recorder import record_run

    return record_run(lambda: caption_source(str(video), checkpoint, realtime=realtime), store=str(store))


def authors_way(video: Path, checkpoint: Path, store: Path, L: int = 30) -> tuple[float, int, int]:
    """Every clip re-runs the CNN (eager PyTorch) over all of its L frames, as the authors' code did."""
    import torch

    from rsk.captioner.backbone import load_backbone
    from rsk.captioner.model import load_checkpoint
    from rsk.captioner.stream import clips, open_source
    from rsk.kb.graph.dynamic_graph import DynamicGraph

    model = load_checkpoint(checkpoint)
    cnn = load_backbone(runtime="torch")
    source = open_source(video)
    dg = DynamicGraph(str(store), source=str(video), model=f"urn:rsk:model:{model.sha256_12}", fps=source.fps)
    frames = n_clips = 0

    def counted():
        nonlocal frames
        for f in source:
            frames += 1
            yield f

    start = time.perf_counter()
    try:
        for clip in clips(counted(), L=L):
            feats = cnn([f.image for f in clip.frames])  # (L, C, H, W): all L frames, every clip
            caption = model.caption(torch.from_numpy(feats), clip.start, clip.end)
            dg.add_clip(caption.text, clip.start, clip.end, source.fps, confidence=caption.confidence,
                        token_probs=caption.probs, start=clip.frames[0].t, end=clip.frames[-1].t)
            n_clips += 1
    finally:
        dg.close()
    return time.perf_counter() - start, frames, cnn.frames_seen


def backbone_ms(n_batches: int = 4, batch: int = 15) -> dict[str, float]:
    from rsk.captioner.backbone import load_backbone, resize_frames

    rng = np.random.default_rng(0)
    images = resize_frames([rng.integers(0, 255, (480, 640, 3), dtype=np.uint8) for _ in range(batch)])
    out = {}
    results = {}
    # the whole network on both runtimes, and the shipped checkpoint's map (the network up to its 11th block)
    for key, name, runtime in (("onnx", "efficientnet-lite0", "onnx"), ("torch", "efficientnet-lite0", "torch"),
                               ("s16", "efficientnet-lite0-s16", "onnx")):
        b = load_backbone(name, runtime=runtime)
        results[key] = b._run(images)
        start = time.perf_counter()
        for _ in range(n_batches):
            b._run(images)
        out[key] = (time.perf_counter() - start) / (n_batches * batch) * 1000
    out["max_abs_diff"] = float(np.abs(results["onnx"] - results["torch"]).max())
    return out


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=900, help="frames of the 640x480 test video (30 fps)")
    parser.add_argument("--authors-frames", type=int, default=300, help="frames the authors' way runs over")
    parser.add_argument("--latency-frames", type=int, default=300, help="frames of the real-time latency run")
    parser.add_argument("--checkpoint", type=Path, default=None, help="measure this checkpoint instead of the shipped one")
    args = parser.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="rsk-bench-caption-"))
    video = make_video(ROOT / "build" / "bench" / f"caption_640x480_{args.frames}.mp4", args.frames)
    short = make_video(ROOT / "build" / "bench" / f"caption_640x480_{args.authors_frames}.mp4", args.authors_frames)
    lat_video = make_video(ROOT / "build" / "bench" / f"caption_640x480_{args.latency_frames}.mp4", args.latency_frames)
    models = checkpoints_for_bench(work)
    if args.checkpoint is not None:
        models["shipped"] = (args.checkpoint, f"given checkpoint {args.checkpoint.name}")
    import resource

    import torch

    from rsk.captioner.model import load_checkpoint

    load_before = os.getloadavg()
    ours(short, models["paper"][0], work / "warm")  # exports/loads the ONNX file, warms caches
    runs = {name: ours(video, path, work / f"ours-{name}") for name, (path, _) in models.items()}
    seconds, a_frames, a_cnn = authors_way(short, models["paper"][0], work / "authors")
    rt = ours(lat_video, models["shipped"][0], work / "latency", realtime=True)
    micro = backbone_ms()
    load_after = os.getloadavg()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    a_fps = a_frames / seconds
    lat_ms = [x * 1000 for x in rt.latencies]
    print(f"`rsk caption` on a 640x480 30 fps video (mp4v); {os.cpu_count()} CPU cores, torch {torch.__version__}, "
          f"onnxruntime backbone; load average (1 min) before {load_before[0]:.2f}, after {load_after[0]:.2f}")
    print()
    print("| pipeline | model | frames | CNN frames | seconds | frames/s | vs authors' way |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for name, run in runs.items():
        cnn = run.frames if load_checkpoint(models[name][0]).frame_stride == 1 else "1 in 3"
        print(f"| ours: decode, resize, onnxruntime CNN once per frame (batches of 15), model, embedded store | "
              f"{models[name][1]} | {run.frames} | {cnn} | {run.seconds:.1f} | {run.fps:.1f} | {run.fps / a_fps:.1f}x |")
    print(f"| authors' way: same decode and model, eager CNN (EfficientNet-Lite0) over all 30 frames of every clip, embedded store | "
          f"{models['paper'][1]} | {a_frames} | {a_cnn} | {seconds:.1f} | {a_fps:.1f} | 1.0x |")
    print()
    print("| latency, last frame decoded -> triples stored (file read at 30 fps, --realtime) | p50 ms | p95 ms | max ms | clips | dropped frames |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    print(f"| ours, {models['shipped'][1]} | {pct(lat_ms, 0.5):.0f} | {pct(lat_ms, 0.95):.0f} | {max(lat_ms):.0f} | "
          f"{len(lat_ms)} | {rt.dropped} |")
    print()
    print("| backbone alone, batches of 15 at 224 px | ms/frame |")
    print("| --- | ---: |")
    print(f"| EfficientNet-Lite0, onnxruntime | {micro['onnx']:.1f} |")
    print(f"| EfficientNet-Lite0, eager PyTorch (channels_last) | {micro['torch']:.1f} |")
    print(f"| EfficientNet-Lite0 up to its stride-16 map (efficientnet-lite0-s16), onnxruntime | {micro['s16']:.1f} |")
    print(f"| max abs difference of the features (values up to 6) | {micro['max_abs_diff']:.1e} |")
    print()
    print(f"peak resident memory of the benchmark process: {peak_mb:.0f} MB")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
