"""Caption whole video files with one or more checkpoints, the way `rsk caption` does, and keep the clips.

    [run] = caption_checkpoints([Path("examples/pour.mp4")], [default_checkpoint()], tail=True)
    run.clips[0].text, run.clips[0].confidence, run.clips[0].end_seconds

Every clip comes from `captioned_clips`, the one call into the streaming pipeline (the same source
opening, backbone and `caption_stream` as `rsk caption`), so an evaluation measures what users get;
when the pipeline changes, that function is the one place to follow it. Also: the checkpoints a
command names (`checkpoint_paths`) and a contact sheet of frames with their captions.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rsk.captioner.backbone import Backbone, load_backbone
from rsk.captioner.pipeline import caption_stream
from rsk.captioner.runtime import Captioner, default_checkpoint, load_captioner
from rsk.captioner.stream import open_source
from rsk.clip import ClipObservation
from rsk.errors import CheckpointError, UsageError


@dataclass(frozen=True)
class VideoClip:
    """One captioned clip of a video file: its frames and times, the caption text and confidence."""

    video: str
    index: int
    start_frame: int
    end_frame: int
    start_seconds: float
    end_seconds: float
    text: str
    confidence: float
    probs: tuple[float, ...]
    grounded: bool = False  # the words came from perception, named through the ontology


@dataclass
class VideoRun:
    """One checkpoint's clips over a list of videos."""

    name: str  # the checkpoint's variant and file, e.g. `seq2seq-concat-att (rsk-seq2seq-concat-att.pt)`
    checkpoint: str
    sha256_12: str | None
    clip_len: int
    vocabulary: tuple[str, ...] = ()  # the words the model can say
    clips: list[VideoClip] = field(default_factory=list)
    frames: int = 0
    seconds: float = 0.0


def checkpoint_paths(checkpoints: Sequence[Path] = (), variants_dir: Path | None = None) -> list[Path]:
    """The checkpoints named (in order), then DIR/<variant>/best.pt of each variant; the shipped one if none."""
    from rsk.captioner.config import VARIANTS

    paths = [Path(p) for p in checkpoints]
    if variants_dir is not None:
        found = [Path(variants_dir) / v / "best.pt" for v in VARIANTS if (Path(variants_dir) / v / "best.pt").is_file()]
        if not found:
            raise CheckpointError(f"{variants_dir}: no <variant>/best.pt inside (train them with `rsk train --all-variants`)")
        paths += found
    return paths or [default_checkpoint()]


def captioned_clips(source: str | Path, model: Captioner, backbone: Backbone, tail: bool = True,
                    beam_size: int = 1, perception: Sequence[str] | None = None,
                    fps: Callable[[float], float | None] | None = None) -> Iterator[ClipObservation]:
    """The clips `rsk caption SOURCE [--tail]` stores, one by one (window: the checkpoint's), with
    `perception` (the synsets to look for) measuring the clips the model finds unfamiliar, as
    `caption_source` does. `fps(decoded rate)`, given, may name another rate to read the source at,
    as `rsk caption --fps` does."""
    src = open_source(str(source))
    rate = fps(float(getattr(src, "fps", 30.0) or 30.0)) if fps is not None else None
    if rate is not None:  # frame times are index / fps when read, so the file need not be opened again
        src.fps = float(rate)
    watcher = None
    if perception is not None:
        from rsk.captioner.perception.hands import load_hand_finder
        from rsk.captioner.perception.scene import SceneWatcher

        watcher = SceneWatcher(synsets=list(perception), make_hands=load_hand_finder,
                               fps=float(getattr(src, "fps", 30.0) or 30.0))
    return caption_stream(src, model, backbone=backbone, tail=tail, beam_size=beam_size, watcher=watcher)


def caption_videos(videos: Sequence[Path], model: Captioner, backbone: Backbone, name: str = "",
                   tail: bool = True, beam_size: int = 1, progress: bool = False,
                   perception: Sequence[str] | None = None, name_clips: Callable | None = None,
                   rates: Sequence[Callable[[float], float | None] | None] | None = None) -> VideoRun:
    """Caption every clip of every video with one loaded model. `name_clips(clips, hop)`, given, turns
    each video's clips into the ones users get (rsk.kb.ontology.grounding.ground_clips: `rsk caption`
    names clips through the ontology; the captioner cannot import it, so the caller hands it in).
    `rates[i]`, given, picks the rate to read video i at from its decoded one (captioned_clips' `fps`)."""
    from tqdm import tqdm

    path = Path(model.path) if model.path is not None else default_checkpoint()
    run = VideoRun(name or f"{model.model_config.variant} ({path.name})", str(path), model.sha256_12, model.clip_len,
                   tuple(model.vocab.words))
    bar = tqdm(total=len(videos), desc=f"captioning ({path.name})", unit="video", file=sys.stderr,
               disable=not progress, leave=False)
    started = time.perf_counter()
    for i, video in enumerate(videos):
        last = -1
        clips = captioned_clips(video, model, backbone, tail=tail, beam_size=beam_size, perception=perception,
                                fps=rates[i] if rates is not None else None)
        if name_clips is not None:
            clips = name_clips(clips, None)  # the hop: half the first clip's window (caption_stream's)
        for clip in clips:
            run.clips.append(VideoClip(str(video), clip.index, clip.start_frame, clip.end_frame, clip.start,
                                       clip.end, clip.text, clip.confidence, tuple(clip.probs),
                                       clip.named_by == "perception"))
            last = max(last, clip.end_frame)
        run.frames += last + 1
        bar.update(1)
    run.seconds = time.perf_counter() - started
    bar.close()
    return run


def caption_checkpoints(videos: Sequence[Path], checkpoints: Sequence[Path], tail: bool = True, beam_size: int = 1,
                        runtime: str = "onnx", progress: bool = False, perception: Sequence[str] | None = None,
                        name_clips: Callable | None = None,
                        rates: Sequence[Callable[[float], float | None] | None] | None = None) -> list[VideoRun]:
    """One VideoRun per checkpoint, in order. Every checkpoint loads before any video is decoded, so a
    bad file fails at once; models on the same backbone share it. Runs are named `variant (file)`,
    or `variant (path)` where two files have one name."""
    if beam_size < 1:
        raise UsageError(f"--beam {beam_size}: must be at least 1")
    models = [load_captioner(p, runtime=runtime) for p in checkpoints]
    names = [Path(p).name for p in checkpoints]
    backbones: dict[str, Backbone] = {}
    runs = []
    for path, model in zip(checkpoints, models):
        backbone_name = model.backbone.get("name") or "efficientnet-lite0"
        if backbone_name not in backbones:
            backbones[backbone_name] = load_backbone(backbone_name, runtime=runtime)
        shown = Path(path).name if names.count(Path(path).name) == 1 else str(path)
        runs.append(caption_videos(videos, model, backbones[backbone_name], f"{model.model_config.variant} ({shown})",
                                   tail=tail, beam_size=beam_size, progress=progress, perception=perception,
                                   name_clips=name_clips, rates=rates))
    return runs


def _wrap(cv2, line: str, width: int, scale: float) -> list[str]:
    """Words of `line` in as few pieces as fit `width` pixels at font `scale`."""
    out: list[str] = []
    for word in line.split():
        joined = f"{out[-1]} {word}" if out else word
        if out and cv2.getTextSize(joined, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] <= width - 4:
            out[-1] = joined
        else:
            out.append(word)
    return out or [""]


def contact_sheet(rows: Sequence[tuple[Path, Sequence[tuple[int, Sequence[str]]]]], width: int = 320) -> bytes:
    """A PNG: one row per video, one tile per (frame index, caption lines), the lines (wrapped) under the frame."""
    import cv2

    line_h, pad, scale = 12, 2, 0.34
    wrapped = [[(index, [piece for line in lines for piece in _wrap(cv2, line, width, scale)]) for index, lines in picks]
               for _, picks in rows]
    most_lines = max((len(lines) for picks in wrapped for _, lines in picks), default=1)
    tiles_per_row = max((len(picks) for picks in wrapped), default=1)
    out_rows = []
    for (video, _), picks in zip(rows, wrapped):
        wanted = {index: lines for index, lines in picks}
        images: dict[int, np.ndarray] = {}
        with open_source(str(video)) as src:
            for frame in src:
                if frame.index in wanted:
                    images[frame.index] = frame.image
                if len(images) == len(wanted) or frame.index > max(wanted, default=-1):
                    break
        tiles = []
        for index, lines in picks:
            rgb = images.get(index)
            height = int(round(width * 9 / 16)) if rgb is None else int(round(width * rgb.shape[0] / rgb.shape[1]))
            height = min(height, width)
            frame_img = np.full((height, width, 3), 128, np.uint8) if rgb is None else cv2.resize(
                cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), (width, height), interpolation=cv2.INTER_AREA)
            text = np.full((pad + line_h * most_lines, width, 3), 255, np.uint8)
            for k, line in enumerate(lines):
                cv2.putText(text, line, (2, pad + line_h * (k + 1) - 3), cv2.FONT_HERSHEY_SIMPLEX, scale,
                            (0, 0, 0), 1, cv2.LINE_AA)
            tile = np.vstack([frame_img, text])
            tiles.append(np.pad(tile, ((1, 1), (1, 1), (0, 0)), constant_values=255))
        tallest = max(t.shape[0] for t in tiles) if tiles else 1
        tiles = [np.pad(t, ((0, tallest - t.shape[0]), (0, 0), (0, 0)), constant_values=255) for t in tiles]
        while len(tiles) < tiles_per_row:
            tiles.append(np.full((tallest, width + 2, 3), 255, np.uint8))
        out_rows.append(np.hstack(tiles))
    image = np.vstack(out_rows) if out_rows else np.full((1, 1, 3), 255, np.uint8)
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError("OpenCV could not encode the contact sheet as PNG")
    return data.tobytes()
