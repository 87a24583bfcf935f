"""Offline backbone features on disk: fp16 memory-mapped shards and a manifest, every frame computed once.

    store = FeatureStore.build(videos, backbone, Path("build/features"))   # skips videos already done
    clip = store.clip("wam_grasp_pour/v01", start=15, end=44)          # (30, C, H, W) float16 view

Overlapping clips share frames, so features are stored per frame, not per clip (the authors re-ran the
CNN on all 30 frames of every clip: half of that work was repeated). A folder holds `index.json`, the
manifest (backbone, frame step, feature shape, and per video its shard file, byte offset, rows and a
stamp of the video), and shard files `shard-*.f16`: the rows of whole videos back to back, raw
float16 (N, C, H, W) each. A writer appends a video to its shard, syncs it, and only then records it
in the manifest, so a killed run leaves at most a torn tail that no entry points to; the next run
cuts such tails off and computes only the videos the manifest lacks. `rsk features` fills a folder
with several worker processes (rsk.captioner.extraction); stores of one file per video (rsk before
the shards) read the same way.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rsk.errors import DatasetError, UsageError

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


SHARD_BYTES = 1 << 30  # a shard takes videos until it holds about this much


class ShardWriter:
    """Appends whole videos to shard files `<root>/shard-<prefix>-<n>.f16`, one at a time."""

    def __init__(self, root: Path, prefix: str, limit: int = SHARD_BYTES):
        self.root, self.prefix, self.limit = Path(root), prefix, limit
        self._n, self._fh = 0, None

    def _shard(self):
        if self._fh is None or self._fh.tell() >= self.limit:
            self.close()
            self._n += 1
            self._fh = open(self.root / f"shard-{self.prefix}-{self._n:03d}.f16", "ab")
        return self._fh

    def write(self, batches: Iterable[np.ndarray]) -> dict[str, Any] | None:
        """Write one video's feature batches ((n, C, H, W) each) -> its manifest entry (file, offset,
        rows, shape), once its bytes are on disk; None for a video without rows."""
        fh = self._shard()
        offset, rows, shape = fh.tell(), 0, None
        for feats in batches:
            feats = np.ascontiguousarray(feats, dtype=np.float16)
            if shape is None:
                shape = [int(d) for d in feats.shape[1:]]
            elif list(feats.shape[1:]) != shape:
                raise DatasetError(f"the backbone gave features of shape {list(feats.shape[1:])} after {shape}")
            fh.write(feats.tobytes())
            rows += len(feats)
        if shape is None:
            return None
        fh.flush()
        os.fsync(fh.fileno())
        return {"file": Path(fh.name).name, "offset": offset, "rows": rows, "shape": shape}

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_index(path: Path) -> dict[str, Any]:
    """A feature folder's index.json, checked: it is read back from a cache folder, so damage (a full
    disk, a hand edit, someone else's folder) is one DatasetError, and every shard it names is a plain
    file name inside the folder (never a path elsewhere that np.memmap would map)."""
    def bad(why: str) -> DatasetError:
        return DatasetError(f"{path}: {why}; delete the folder to recompute the features")

    try:
        index = json.loads(path.read_bytes())
    except OSError as exc:
        raise bad(f"cannot be read ({exc.strerror})") from None
    except (ValueError, RecursionError):
        raise bad("not a valid index (not JSON)") from None
    if not isinstance(index, dict) or not isinstance(index.get("videos"), dict):
        raise bad("not a feature index (no 'videos' table)")
    if "feature_shape" in index and not _shape(index["feature_shape"]):
        raise bad("its feature_shape is not three positive whole numbers")
    for key, entry in index["videos"].items():
        ok = (isinstance(entry, dict) and isinstance(entry.get("file"), str)
              and re.fullmatch(r"shard-[A-Za-z0-9_.-]*\.f16", entry["file"]) is not None
              and all(_count(entry.get(k, 0)) for k in ("offset", "rows", "frames")) and "frames" in entry)
        if not ok:
            raise bad(f"its entry for video {key!r} is damaged")
    return index


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _shape(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 3 and all(_count(v) and v > 0 for v in value)


class Manifest:
    """The index.json of a feature folder: what is stored where, rewritten atomically per video."""

    def __init__(self, root: Path, backbone: str, frame_step: int):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.path = self.root / INDEX
        self.index = (read_index(self.path) if self.path.is_file()
                      else {"backbone": backbone, "frame_step": frame_step, "videos": {}})
        if self.index.get("backbone") != backbone or self.index.get("frame_step", 1) != frame_step:
            raise DatasetError(f"{self.root}: features of backbone {self.index.get('backbone')!r} every "
                               f"{self.index.get('frame_step', 1)} frames, not {backbone!r} every {frame_step}; "
                               "use another --features folder")

    def needs(self, video: VideoFrames) -> bool:
        entry = self.index["videos"].get(video.key)
        return entry is None or (entry["frames"], entry.get("stamp", "")) != (video.n_frames, video.stamp)

    def record(self, key: str, n_frames: int, stamp: str, entry: dict[str, Any]) -> None:
        shape = entry.pop("shape")
        if "feature_shape" in self.index and list(self.index["feature_shape"]) != list(shape):
            raise DatasetError(f"{self.root}: features of shape {self.index['feature_shape']}, new ones {shape}; "
                               "use another --features folder")
        self.index["feature_shape"] = list(shape)
        self.index["videos"][key] = {**entry, "frames": n_frames, "stamp": stamp}
        self.save()

    def save(self) -> None:
        tmp = self.path.with_name(f".{INDEX}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.index, indent=1))
        os.replace(tmp, self.path)

    def tidy(self) -> None:
        """Cut what a killed writer left: shard bytes after the last recorded video, shards and
        temporary files nothing points to."""
        extent: dict[str, int] = {}
        row_bytes = 2 * int(np.prod(self.index.get("feature_shape", [0])))
        for entry in self.index["videos"].values():
            end = entry.get("offset", 0) + entry["rows"] * row_bytes
            extent[entry["file"]] = max(extent.get(entry["file"], 0), end)
        for path in self.root.glob("shard-*.f16"):
            if path.name not in extent:
                path.unlink()
            elif path.stat().st_size > extent[path.name]:
                os.truncate(path, extent[path.name])
        for path in self.root.glob(".*.tmp"):
            path.unlink()


@contextlib.contextmanager
def writing(root: Path):
    """Hold the folder's write lock for the block: one writer at a time (a second one fails at once)."""
    import fcntl

    Path(root).mkdir(parents=True, exist_ok=True)
    with open(Path(root) / ".lock", "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UsageError(f"{root}: another process is writing features here; wait for it or use another folder") from None
        yield


class FeatureStore:
    """Features of many videos under one directory; `index.json` records backbone and shapes."""

    def __init__(self, root: Path):
        self.root = Path(root)
        path = self.root / INDEX
        if not path.is_file():
            raise DatasetError(f"{self.root}: no {INDEX}; compute features first (rsk train does it)")
        self.index = read_index(path)
        if not isinstance(self.index.get("backbone"), str) or not _shape(self.index.get("feature_shape")):
            raise DatasetError(f"{path}: no backbone or feature shape in the index; delete the folder to recompute")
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
                                        offset=entry.get("offset", 0),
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
        (uint8 (n, H, W, 3) -> (n, C, h, w)) in this process; a complete video is kept, so an
        interrupted run resumes. `rsk features` does the same with several processes."""
        root = Path(root)
        with writing(root):
            manifest = Manifest(root, backbone, frame_step)
            manifest.tidy()
            todo = [v for v in videos if manifest.needs(v)]
            total = sum(len(range(0, v.n_frames, frame_step)) for v in todo)
            bar = tqdm(total=total, desc="features", unit="frame", file=sys.stderr, disable=not progress or not total)
            writer = ShardWriter(root, shard_prefix())
            try:
                for video in todo:
                    entry = writer.write(video_batches(video, extract, frame_step, batch, bar.update))
                    if entry is not None:
                        manifest.record(video.key, video.n_frames, video.stamp, entry)
            finally:
                writer.close()
                bar.close()
            if not manifest.path.is_file():
                manifest.save()
        return cls(root)


def shard_prefix() -> str:
    """A name part no other run of a folder has used: shards are never appended to by a later run."""
    import secrets
    import time

    return f"{time.strftime('%Y%m%dT%H%M%S')}-{secrets.token_hex(3)}"


def video_batches(video: VideoFrames, extract: Callable[[np.ndarray], np.ndarray], frame_step: int, batch: int,
                  on_frames: Callable[[int], Any] | None = None) -> Iterator[np.ndarray]:
    """Features of frames 0, k, 2k, ... of a video, `batch` frames at a time, (n, C, h, w) fp16 each."""
    wanted = list(range(0, video.n_frames, frame_step))
    for start in range(0, len(wanted), batch):
        chunk = wanted[start : start + batch]
        yield np.asarray(extract(video.read(chunk)), dtype=np.float16)
        if on_frames is not None:
            on_frames(len(chunk))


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
    """Every annotated video under a dataset root: the RS-RGBD layout (rsk.captioner.datasets reads and
    checks it), or IIT-V2C (a root holding train.txt / test.txt, see load_iit_v2c_labelled)."""
    if (Path(root) / "train.txt").is_file() or (Path(root) / "test.txt").is_file():
        return load_iit_v2c_labelled(Path(root))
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


V2C_FRAMES = 30  # frames of each IIT-V2C clip as the model sees them (the authors' 30)


def load_iit_v2c_labelled(root: Path) -> list[LabelledVideo]:
    """IIT-V2C as training and evaluation read it: each clip of train.txt (split "train") and test.txt
    (split "test") is a video of V2C_FRAMES frames drawn evenly from its frames folder, a longer clip
    subsampled and a shorter one holding some frames twice (the authors padded those with a mean frame
    instead), one segment with its command."""
    from rsk.captioner.datasets import load_iit_v2c

    videos = []
    for split, name in (("train", "train.txt"), ("test", "test.txt")):
        if not (root / name).is_file():
            continue
        stamp = str((root / name).stat().st_mtime_ns)
        for rec in load_iit_v2c(root, split):
            picks = np.linspace(0, len(rec.frames) - 1, V2C_FRAMES).round().astype(int)
            paths = [rec.frames[i] for i in picks]
            read = _read_files(paths)
            size = tuple(read([0]).shape[1:3])
            segments = ((0, V2C_FRAMES - 1, rec.command),)
            videos.append(LabelledVideo(rec.clip_id, split, V2C_FRAMES, size, segments,
                                        VideoFrames(rec.clip_id, V2C_FRAMES, read, f"{stamp}:{len(rec.frames)}")))
    if not videos:
        raise DatasetError(f"{root}: no IIT-V2C clips in train.txt / test.txt")
    return videos


def _read_files(paths: Sequence[Path]) -> Callable[[Sequence[int]], np.ndarray]:
    def read(indices: Sequence[int]) -> np.ndarray:
        import cv2

        images = []
        for i in indices:
            image = cv2.imread(str(paths[i]), cv2.IMREAD_COLOR)
            if image is None:
                raise DatasetError(f"{paths[i]}: cannot read the frame (missing or not an image)")
            images.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
        return np.stack(images)

    return read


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
