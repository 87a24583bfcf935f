"""Offline backbone features on disk: one fp16 memory-mapped file per video, every frame computed once.

    store = FeatureStore.build(videos, backbone, Path("build/features"))   # skips videos already done
    clip = store.clip("wam_grasp_pour/v01", start=15, end=44)          # (30, C, H, W) float16 view

Overlapping clips share frames, so features are stored per frame, not per clip (the authors re-ran the
CNN on all 30 frames of every clip: half of that work was repeated).
"""
from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rsk.errors import DatasetError

INDEX = "index.json"


@dataclass(frozen=True)
class VideoFrames:
    """What the store needs of a video: a stable key and its frames, read lazily in order."""

    key: str  # unique within a dataset, e.g. "wam_grasp_pour/v01"; becomes a file name
    n_frames: int
    read: Callable[[Sequence[int]], np.ndarray]  # frame indices (increasing) -> uint8 (n, H, W, 3) RGB
    stamp: str = ""  # changes when the video changes: its features are then recomputed


LOOK = "~look"  # a recoloured copy of video K has the key K~look1 (training only, extra.recolour_share)


def parent_key(key: str) -> str:
    """The video a recoloured copy was made from (the key itself for an original)."""
    return key.split(LOOK, 1)[0]


def video_look(key: str, copy: int, seed: int) -> dict[str, float]:
    """The look of copy `copy` of video `key`: every hue turned by one angle (OpenCV units, 0-180),
    saturation and brightness scaled. Drawn from (seed, key, copy) alone, so it is reproducible."""
    import random

    rng = random.Random(f"{seed}:{key}:{copy}")
    return {"hue": rng.uniform(0.0, 180.0), "saturation": rng.uniform(0.6, 1.4), "value": rng.uniform(0.8, 1.2)}


def apply_look(images: np.ndarray, look: dict[str, float]) -> np.ndarray:
    """uint8 (n, H, W, 3) RGB frames in another look (video_look): a new colour for every surface,
    shapes, motion and boxes unchanged."""
    import cv2

    out = np.empty_like(images)
    for i, image in enumerate(images):
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV).astype(np.float32)
        hsv[..., 0] = (hsv[..., 0] + look["hue"]) % 180.0
        hsv[..., 1] *= look["saturation"]
        hsv[..., 2] *= look["value"]
        out[i] = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2RGB)
    return out


def recoloured(frames: VideoFrames, copy: int, seed: int) -> VideoFrames:
    """Copy `copy` (1, 2, ...) of a video in a look of its own, as a video of its own for the store."""
    look = video_look(frames.key, copy, seed)
    return VideoFrames(f"{frames.key}{LOOK}{copy}", frames.n_frames, lambda idx: apply_look(frames.read(idx), look),
                       f"{frames.stamp}|{LOOK}{copy}:{seed}")


def _file_name(key: str) -> str:
    return key.replace("/", "__").replace(os.sep, "__") + ".f16"


class FeatureStore:
    """Features of many videos under one directory; `index.json` records backbone and shapes."""

    def __init__(self, root: Path):
        self.root = Path(root)
        path = self.root / INDEX
        if not path.is_file():
            raise DatasetError(f"{self.root}: no {INDEX}; compute features first (rsk train does it)")
        try:
            self.index = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg}); delete the folder to recompute") from None
        self.backbone: str = self.index["backbone"]
        self.shape: tuple[int, int, int] = tuple(self.index["feature_shape"])
        self._maps: dict[str, np.memmap] = {}

    @property
    def keys(self) -> list[str]:
        return list(self.index["videos"])

    def video(self, key: str) -> np.memmap:
        """All stored frames of one video, (N / frame_step, C, H, W) float16, memory-mapped read-only."""
        if key not in self._maps:
            entry = self.index["videos"].get(key)
            if entry is None:
                raise DatasetError(f"{self.root}: no features for video {key!r}; recompute the features")
            self._maps[key] = np.memmap(self.root / entry["file"], dtype=np.float16, mode="r",
                                        shape=(entry.get("rows", entry["frames"]), *self.shape))
        return self._maps[key]

    @property
    def frame_step(self) -> int:
        """Only frames 0, k, 2k, ... are stored (k = 1: every frame)."""
        return int(self.index.get("frame_step", 1))

    def clip(self, key: str, start: int, end: int, stride: int = 1) -> np.ndarray:
        """Frames start..end inclusive (every `stride`-th), (T, C, H, W) float16."""
        k = self.frame_step
        if start % k or stride % k:
            raise DatasetError(f"{self.root}: holds every {k}th frame only; clip start {start} and frame stride "
                               f"{stride} must be multiples of {k} (recompute the features with --frame-stride)")
        return self.video(key)[start // k : end // k + 1 : stride // k]

    @classmethod
    def build(cls, videos: Sequence[VideoFrames], extract: Callable[[np.ndarray], np.ndarray], backbone: str,
              root: Path, batch: int = 16, frame_step: int = 1, progress: bool = False) -> FeatureStore:
        """Compute features of frames 0, k, 2k, ... (k = frame_step) of every video with `extract`
        (uint8 (n, H, W, 3) -> (n, C, h, w)); a complete video is kept, so an interrupted run resumes."""
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        index_path = root / INDEX
        index = (json.loads(index_path.read_text()) if index_path.is_file()
                 else {"backbone": backbone, "frame_step": frame_step, "videos": {}})
        if index.get("backbone") != backbone or index.get("frame_step", 1) != frame_step:
            raise DatasetError(f"{root}: features of backbone {index.get('backbone')!r} every "
                               f"{index.get('frame_step', 1)} frames, not {backbone!r} every {frame_step}; "
                               "use another --features folder")
        todo = [v for v in videos if v.key not in index["videos"]
                or (index["videos"][v.key]["frames"], index["videos"][v.key].get("stamp", "")) != (v.n_frames, v.stamp)]
        total = sum(len(range(0, v.n_frames, frame_step)) for v in todo)
        bar = tqdm(total=total, desc="features", unit="frame", file=sys.stderr, disable=not progress or not total)
        for video in todo:
            path = root / _file_name(video.key)
            tmp = path.with_name(f".{path.name}.tmp")
            out = None
            wanted = list(range(0, video.n_frames, frame_step))
            for start in range(0, len(wanted), batch):
                stop = min(start + batch, len(wanted))
                feats = np.asarray(extract(video.read(wanted[start:stop])), dtype=np.float16)  # (n, C, h, w)
                if out is None:
                    shape = tuple(int(d) for d in feats.shape[1:])
                    if "feature_shape" in index and tuple(index["feature_shape"]) != shape:
                        raise DatasetError(f"{root}: features of shape {index['feature_shape']}, new ones {list(shape)}; "
                                           "use another --features folder")
                    index["feature_shape"] = list(shape)
                    out = np.memmap(tmp, dtype=np.float16, mode="w+", shape=(len(wanted), *shape))
                out[start:stop] = feats
                bar.update(stop - start)
            if out is None:
                continue
            out.flush()
            del out
            os.replace(tmp, path)
            index["videos"][video.key] = {"file": path.name, "frames": video.n_frames, "rows": len(wanted),
                                          "stamp": video.stamp}
            tmp_index = index_path.with_name(f".{INDEX}.tmp")
            tmp_index.write_text(json.dumps(index, indent=1))
            os.replace(tmp_index, index_path)
        bar.close()
        if not index_path.is_file():
            index_path.write_text(json.dumps(index, indent=1))
        return cls(root)


@dataclass(frozen=True)
class LabelledVideo:
    """A dataset video as training and evaluation need it: frames, annotated segments, target boxes."""

    key: str  # "<task>/<video>"
    split: str  # train, stream, unknown, complex
    n_frames: int
    frame_size: tuple[int, int]  # (height, width)
    segments: tuple[tuple[int, int, str], ...]  # (start, end inclusive, command sentence)
    frames: VideoFrames
    record: Any = None  # the rsk.captioner.datasets.VideoRecord it was read from

    def caption_at(self, frame: int) -> str | None:
        """The command of the segment holding `frame` (the authors label a clip by its last frame)."""
        for start, end, text in self.segments:
            if start <= frame <= end:
                return text
        return None

    def target_boxes(self) -> list[list[float] | None]:
        """Per frame, the box (x0, y0, x1, y1) in pixels of the current action's target, or None
        (the generator's ground truth, boxes.jsonl; real RS-RGBD videos have none)."""
        if self.record is None or self.record.boxes_path is None:
            return [None] * self.n_frames
        from rsk.captioner.datasets import iter_boxes

        return [rec.get("target_box") for rec in iter_boxes(self.record)]


def clip_box(boxes: list[list[float] | None], start: int, end: int, stride: int = 1) -> tuple[float, float, float, float] | None:
    """The union (x0, y0, x1, y1) of per-frame target boxes over the frames a model sees of a clip
    (start..end, every stride-th), as the pointing game scores it; None where no frame has one."""
    seen = [b for b in boxes[start : end + 1 : stride] if b]
    if not seen:
        return None
    return (min(b[0] for b in seen), min(b[1] for b in seen), max(b[2] for b in seen), max(b[3] for b in seen))


def sample_clips(video: LabelledVideo, length: int, step: int) -> list[tuple[int, int, str]]:
    """Clips of `length` frames starting every `step` frames, each labelled by the segment that holds
    its last frame; clips whose last frame is in no segment are dropped (the authors' rule)."""
    out = []
    for start in range(0, video.n_frames - length + 1, step):
        end = start + length - 1
        text = video.caption_at(end)
        if text is not None:
            out.append((start, end, text))
    return out


def _read_pngs(folder: Path) -> Callable[[Sequence[int]], np.ndarray]:
    def read(indices: Sequence[int]) -> np.ndarray:
        import cv2

        images = []
        for i in indices:
            path = folder / f"{i}_rgb.png"
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise DatasetError(f"{path}: cannot read the frame (missing or not an image)")
            images.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
        return np.stack(images)

    return read


def _read_video(path: Path) -> Callable[[Sequence[int]], np.ndarray]:
    def read(indices: Sequence[int]) -> np.ndarray:
        import cv2

        cap = cv2.VideoCapture(str(path))
        try:
            cap.set(cv2.CAP_PROP_POS_FRAMES, indices[0])
            wanted, images, i = set(indices), [], indices[0]
            while i <= indices[-1]:
                ok, image = cap.read()
                if not ok:
                    raise DatasetError(f"{path}: cannot decode frame {i}")
                if i in wanted:
                    images.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
                i += 1
        finally:
            cap.release()
        return np.stack(images)

    return read


def load_labelled(root: Path) -> list[LabelledVideo]:
    """Every annotated video under an RS-RGBD-layout root (rsk.captioner.datasets reads and checks it)."""
    from rsk.captioner.datasets import load_rsrgbd

    records = load_rsrgbd(Path(root))
    if not records:
        raise DatasetError(f"{root}: no annotated videos (<task>/<video>/semantics/command.txt)")
    videos = []
    for rec in records:
        if rec.n_frames == 0:
            raise DatasetError(f"{rec.path}: the video has no frames")
        read = _read_video(rec.video) if rec.video is not None else _read_pngs(rec.source)
        meta_path = rec.path / "meta.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        size = (int(meta["height"]), int(meta["width"])) if "height" in meta else tuple(read([0]).shape[1:3])
        command = rec.path / "semantics" / "command.txt"
        stamp = f"{meta.get('video_seed', '')}:{command.stat().st_mtime_ns}"
        key = f"{rec.task}/{rec.name}"
        videos.append(LabelledVideo(key, rec.split, rec.n_frames, size, tuple(rec.segments),
                                    VideoFrames(key, rec.n_frames, read, stamp), rec))
    return videos


def default_features_dir(data_root: Path, backbone: str, frame_step: int) -> Path:
    """Where features of a dataset are cached unless --features says otherwise."""
    import hashlib

    from rsk.captioner.backbone import cache_dir

    digest = hashlib.sha256(str(Path(data_root).resolve()).encode()).hexdigest()[:12]
    return cache_dir() / "features" / f"{Path(data_root).resolve().name}-{digest}" / f"{backbone}-every{frame_step}"


def dataset_features(videos: Sequence[LabelledVideo], backbone: str, frame_step: int, data_root: Path,
                     features_dir: Path | None = None, threads: int = 1, progress: bool = False) -> FeatureStore:
    """The feature store of these videos, computing (with rsk.captioner.backbone) only what is missing."""
    root = Path(features_dir) if features_dir is not None else default_features_dir(data_root, backbone, frame_step)
    index = root / INDEX
    if index.is_file():
        store = FeatureStore(root)
        entries = store.index["videos"]
        if store.backbone == backbone and store.frame_step == frame_step and all(
                v.key in entries and (entries[v.key]["frames"], entries[v.key].get("stamp", "")) == (v.n_frames, v.frames.stamp)
                for v in videos):
            return store  # nothing to compute: do not even load the backbone
    from rsk.captioner.backbone import load_backbone

    net = load_backbone(backbone, threads=threads)
    return FeatureStore.build([v.frames for v in videos], net, backbone, root, batch=16, frame_step=frame_step,
                              progress=progress)
