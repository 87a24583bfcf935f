"""`rsk features`: backbone features of a whole dataset, by several worker processes, resumable.

    run = extract_dataset(Path("data/rs-rgbd"), Path("build/features"), backbone="efficientnet-lite0-s16",
                          frame_step=3, workers=2)
    run.computed, run.skipped, run.frames_per_second

Each worker process loads the backbone once (onnxruntime on its share of the CPU cores, or PyTorch on
the GPU, in larger batches, when one is there), takes videos from a queue, decodes them and appends
their features to shards of its own (rsk.captioner.features.ShardWriter); the parent records each
finished video in the manifest, so a run stopped at any point (Ctrl-C, a kill, a crash) resumes with
the videos it had not finished. `rsk train --features DIR` and `rsk evaluate --features DIR` read the
folder; a training run never recomputes what is there.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import queue
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rsk.errors import DatasetError, RskError, UsageError

CPU_BATCH, GPU_BATCH = 16, 64


@dataclass
class ExtractionRun:
    """What a `rsk features` run did."""

    root: Path
    videos: int  # videos of the dataset asked for
    computed: int = 0  # videos whose features this run computed
    skipped: int = 0  # videos already in the folder
    frames: int = 0  # frames this run put through the backbone
    frames_total: int = 0  # frames of the videos this run had to compute
    seconds: float = 0.0
    workers: int = 1
    device: str = "cpu"
    interrupted: bool = False
    failures: list[str] = field(default_factory=list)

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def summary(self) -> str:
        text = (f"features of {self.videos} videos in {self.root}: {self.computed} computed "
                f"({self.frames} frames, {self.frames_per_second:.0f} frames/s, {self.workers} "
                f"worker{'s' if self.workers != 1 else ''} on {self.device}), {self.skipped} already there")
        return ("interrupted: " if self.interrupted else "") + text


def feature_device(device: str) -> str:
    """"cpu" or "cuda" for --device auto|cpu|cuda; auto is the GPU only where torch sees one (never
    importing torch on an install without it)."""
    if device not in ("auto", "cpu", "cuda"):
        raise UsageError(f"--device {device}: choose auto, cpu or cuda")
    if device == "cpu":
        return "cpu"
    import importlib.util

    if importlib.util.find_spec("torch") is None:
        if device == "cuda":
            raise UsageError("--device cuda needs PyTorch with CUDA: pip install 'rsk[train]' (a CUDA build of torch)")
        return "cpu"
    from rsk.captioner.distributed import select_device

    return select_device(device).type


def _backbone(name: str, device: str, threads: int):
    from rsk.captioner.backbone import load_backbone

    if device == "cuda":
        return load_backbone(name, runtime="torch", device="cuda")
    return load_backbone(name, threads=threads)


def _worker(index: int, root: str, out: str, prefix: str, backbone: str, frame_step: int, device: str,
            threads: int, batch: int, tasks, results) -> None:
    """A worker process: videos from `tasks` (keys; None ends), their entries and frame counts to `results`."""
    from rsk.captioner.features import ShardWriter, load_labelled, video_batches

    writer = None
    try:
        videos = {v.key: v.frames for v in load_labelled(Path(root))}
        net = _backbone(backbone, device, threads)
        writer = ShardWriter(Path(out), f"{prefix}-w{index}")
        while (key := tasks.get()) is not None:
            video = videos[key]
            entry = writer.write(video_batches(video, net, frame_step, batch, lambda n: results.put(("frames", n))))
            results.put(("video", key, video.n_frames, video.stamp, entry))
        results.put(("done", index))
    except RskError as exc:
        results.put(("error", f"{exc}"))
    except BaseException as exc:  # a bug or a signal: say which, the parent stops the run
        results.put(("error", f"worker {index}: {type(exc).__name__}: {exc}"))
    finally:
        if writer is not None:
            writer.close()


def extract_dataset(data: Path, out: Path, backbone: str, frame_step: int = 1, workers: int = 1,
                    device: str = "auto", batch: int | None = None, splits: Sequence[str] = (),
                    on_progress: Callable[[ExtractionRun], Any] | None = None) -> ExtractionRun:
    """Features of every annotated video of `data` (or of `splits`) into `out`, skipping what is there.

    `on_progress(run)` is called as frames and videos come in (the CLI's progress bar).
    """
    from rsk.captioner.backbone import BACKBONES
    from rsk.captioner.features import Manifest, load_labelled, shard_prefix, writing

    if backbone not in BACKBONES:
        raise UsageError(f"unknown backbone {backbone!r}; choose one of {', '.join(BACKBONES)}")
    if frame_step < 1:
        raise UsageError(f"--frame-step {frame_step}: must be at least 1")
    if workers < 1:
        raise UsageError(f"--workers {workers}: must be at least 1")
    if batch is not None and batch < 1:
        raise UsageError(f"--batch {batch}: must be at least 1")
    kind = feature_device(device)
    videos = load_labelled(Path(data))
    unknown = set(splits) - {v.split for v in videos}
    if unknown:
        raise UsageError(f"no videos of split(s) {', '.join(sorted(unknown))} in {data}")
    videos = [v for v in videos if not splits or v.split in splits]
    out = Path(out)
    started = time.perf_counter()
    with writing(out):
        manifest = Manifest(out, backbone, frame_step)
        manifest.tidy()
        todo = sorted((v for v in videos if manifest.needs(v.frames)), key=lambda v: -v.n_frames)  # long ones first
        run = ExtractionRun(out, len(videos), skipped=len(videos) - len(todo), workers=min(workers, max(1, len(todo))),
                            device=kind, frames_total=sum(len(range(0, v.n_frames, frame_step)) for v in todo))
        if not todo:
            if not manifest.path.is_file():
                manifest.save()
            return run
        threads = max(1, (os.cpu_count() or 1) // run.workers)
        size = batch or (GPU_BATCH if kind == "cuda" else CPU_BATCH)
        ctx = mp.get_context("spawn")  # a clean interpreter per worker: no forked onnxruntime or CUDA state
        tasks, results = ctx.Queue(), ctx.Queue()
        for v in todo:
            tasks.put(v.key)
        for _ in range(run.workers):
            tasks.put(None)
        prefix = shard_prefix()
        procs = [ctx.Process(target=_worker, args=(i, str(data), str(out), prefix, backbone, frame_step, kind, threads,
                                                   size, tasks, results), daemon=True) for i in range(run.workers)]
        for p in procs:
            p.start()
        done_workers = 0
        try:
            while done_workers < run.workers:
                try:
                    message = results.get(timeout=1.0)
                except queue.Empty:
                    dead = [p for p in procs if p.exitcode not in (None, 0)]
                    if dead:
                        raise DatasetError(f"a feature worker died (exit code {dead[0].exitcode}); run `rsk features` "
                                           "again to resume") from None
                    continue
                if message[0] == "frames":
                    run.frames += message[1]
                elif message[0] == "video":
                    _, key, n_frames, stamp, entry = message
                    if entry is not None:
                        manifest.record(key, n_frames, stamp, entry)
                    run.computed += 1
                elif message[0] == "done":
                    done_workers += 1
                elif message[0] == "error":
                    raise DatasetError(message[1])
                if on_progress is not None:
                    on_progress(run)
        except KeyboardInterrupt:
            run.interrupted = True
        finally:
            for p in procs:
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(timeout=10)
            run.seconds = time.perf_counter() - started
    return run
