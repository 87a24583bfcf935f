"""Write planned videos to disk in the RS-RGBD layout, with per-frame ground truth beside it.

    report = write_dataset(Path("data"), videos=40, split="train", workers=2)

Layout (png): <root>/<task>/<video>/<video>/<i>_rgb.png, <root>/<task>/<video>/semantics/{command,
action,kb}.txt, <root>/<task>/<video>/boxes.jsonl (one JSON object per frame) and meta.json.
With fmt="mp4" the frames folder is replaced by <root>/<task>/<video>/<video>.mp4 (mp4v).
A video is written into a hidden temporary folder and renamed when complete, so an interrupted
run never leaves half a video under its real name.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from rsk.errors import UsageError, VideoError

from .tasks import SPLITS, VideoPlan, plan_video

FORMATS = ("png", "mp4")
GENERATOR = "rsk-synth/1"


@dataclass
class SynthReport:
    root: Path
    videos: list[Path] = field(default_factory=list)
    frames: int = 0
    seconds: float = 0.0


def split_counts(split: str, videos: int) -> dict[str, int]:
    """How many videos each split gets; `all` gives each evaluation split a tenth (at least one)."""
    if videos < 1:
        raise UsageError(f"--videos {videos}: need at least 1")
    if split == "all":
        ev = max(1, videos // 10)
        counts = {"train": max(videos - 3 * ev, 0), "stream": ev, "unknown": ev, "complex": ev}
        return {k: v for k, v in counts.items() if v}
    if split not in SPLITS:
        raise UsageError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)} or all")
    return {split: videos}


def _records(segments: list[tuple[int, int, str]]) -> str:
    return "".join(f"{a}, {b}\n{text}\n\n" for a, b, text in segments)


def semantics(plan: VideoPlan) -> dict[str, str]:
    """The three annotation files of a video: command, action and kb (RS-RGBD 3-line records)."""
    command, action, kb = [], [], []
    for a, b, ph in plan.segments():
        command.append((a, b, ph.command))
        words = ph.command.split()
        objs = [t for t in words[2:] if t not in ("from", "to", "with")]
        action.append((a, b, ", ".join([ph.action, words[0], *objs])))
        kb.append((a, b, ", ".join(ph.kb)))
    return {"command": _records(command), "action": _records(action), "kb": _records(kb)}


def video_dir(root: Path, plan: VideoPlan) -> Path:
    return root / plan.task / plan.name


def write_video(plan: VideoPlan, root: Path, fmt: str = "png", overwrite: bool = False) -> tuple[Path, int]:
    """Render and write one video; returns its folder and frame count."""
    import cv2

    # fast zlib level with the SUB filter: ~40% less CPU than the default filters at the same size
    PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
    final = video_dir(root, plan)
    if final.exists() and not overwrite:
        raise UsageError(f"{final} exists; pass --overwrite or choose another OUT_DIR")
    tmp = final.with_name(f".{final.name}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "semantics").mkdir(parents=True)
    sc = plan.scene
    writer = None
    frames_dir = tmp / plan.name
    if fmt == "png":
        frames_dir.mkdir()
    else:
        mp4 = tmp / f"{plan.name}.mp4"
        writer = cv2.VideoWriter(str(mp4), cv2.VideoWriter_fourcc(*"mp4v"), plan.fps, (sc.width, sc.height))
        if not writer.isOpened():
            raise VideoError(f"{mp4}: OpenCV cannot write mp4v here (an OpenCV build without FFmpeg?); use --format png")
    n = 0
    try:
        n = _write_frames(plan, tmp, frames_dir, writer, PNG_PARAMS)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)  # an interrupted video leaves nothing behind
        raise
    finally:
        if writer is not None:
            writer.release()
    for kind, text in semantics(plan).items():
        (tmp / "semantics" / f"{kind}.txt").write_text(text)
    meta = {
        "generator": GENERATOR, "name": plan.name, "task": plan.task, "split": plan.split, "index": plan.index,
        "video_seed": plan.seed, "fps": plan.fps, "width": sc.width, "height": sc.height, "n_frames": n,
        "format": fmt, "view": sc.view, "domain": sc.domain, "texture": sc.texture,
        "objects": [{"id": o.label, "token": o.token, "shape": o.shape, "material": o.material,
                     "substance": o.substance, "fill": round(o.fill, 3)} for o in plan.objects],
        "manipulators": sorted(plan.actors),
    }
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    return final, n


def _write_frames(plan: VideoPlan, tmp: Path, frames_dir: Path, writer, png_params) -> int:
    from .render import render_video
    import cv2

    n = 0
    with open(tmp / "boxes.jsonl", "w") as boxes:
        for image, truth in render_video(plan):
            if writer is not None:
                writer.write(image)
            elif not cv2.imwrite(str(frames_dir / f"{n}_rgb.png"), image, png_params):
                raise VideoError(f"{frames_dir}: cannot write frame {n} (disk full or read-only?)")
            boxes.write(json.dumps(truth, separators=(",", ":")) + "\n")
            n += 1
    return n


def _job(args) -> tuple[str, int]:
    split, index, seed, width, height, fmt, root, overwrite = args
    plan = plan_video(split, index, seed, width, height)
    path, n = write_video(plan, Path(root), fmt, overwrite)
    return str(path), n


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)  # one core per worker: the pool, not OpenCV, spreads the work


def write_dataset(root: Path, videos: int = 40, seed: int = 0, split: str = "train", width: int = 320,
                  height: int = 240, fmt: str = "png", workers: int = 1, overwrite: bool = False,
                  progress: Callable[[int, int], None] | None = None) -> SynthReport:
    """Generate `videos` videos of a split (or `all` splits) under `root`.

    `progress(frames_of_the_video, total_videos)` is called once per finished video.
    """
    if fmt not in FORMATS:
        raise UsageError(f"--format {fmt!r}: choose png or mp4")
    if width < 64 or height < 48 or width > 4096 or height > 4096:
        raise UsageError(f"--size {width}x{height}: use between 64x48 and 4096x4096")
    if fmt == "mp4" and (width % 2 or height % 2):
        raise UsageError(f"--size {width}x{height}: mp4 needs an even width and height "
                         f"(e.g. {width - width % 2}x{height - height % 2})")
    if workers < 1:
        raise UsageError(f"--workers {workers}: need at least 1")
    counts = split_counts(split, videos)
    jobs = [(s, i, seed, width, height, fmt, str(root), overwrite) for s, n in counts.items() for i in range(n)]
    if not overwrite:
        for s, i, *_ in jobs:
            plan_name = plan_video(s, i, seed, 64, 48)  # cheap: names only depend on split, seed, index
            path = video_dir(root, plan_name)
            if path.exists():
                raise UsageError(f"{path} exists; pass --overwrite or choose another OUT_DIR")
    root.mkdir(parents=True, exist_ok=True)
    report = SynthReport(root)
    t0 = time.perf_counter()
    total = len(jobs)
    if workers == 1 or total == 1:
        _init_worker()
        results = map(_job, jobs)
        for path, n in results:
            report.videos.append(Path(path))
            report.frames += n
            if progress:
                progress(n, total)
    else:
        with mp.get_context("spawn").Pool(min(workers, total), initializer=_init_worker) as pool:
            for path, n in pool.imap_unordered(_job, jobs):
                report.videos.append(Path(path))
                report.frames += n
                if progress:
                    progress(n, total)
    report.videos.sort()
    report.seconds = time.perf_counter() - t0
    return report
