"""Dataset loaders: RS-RGBD (and `rsk synth` output, the same layout plus boxes) and IIT-V2C.

    videos = load_rsrgbd("data", split_filter="train")
    clips = [c for v in videos for c in clip_samples(v, L=30)]

Every reader validates as it reads: a malformed record raises `DatasetError` naming the file and
line. RS-RGBD layout (../shared/reference/README.md):
    <root>/<task>/<video>/<video>/<i>_rgb.png    (or <root>/<task>/<video>/<video>.mp4)
    <root>/<task>/<video>/semantics/{command,action,kb}.txt    3-line records
    <root>/<task>/<video>/boxes.jsonl            per-frame ground truth (synthetic data only)
Depth files (`<i>_depth.npy`) are ignored.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from rsk.errors import DatasetError, UsageError

RGB = re.compile(r"^(\d+)_rgb\.png$")
SPAN = re.compile(r"^\s*(\d+)\s*,\s*(\d+)\s*$")
EVAL_SPLITS = ("stream", "unknown", "complex")
RS_RGBD_FPS = 30.0
IIT_V2C_FPS = 15.0


@dataclass(frozen=True)
class Segment:
    """One annotation record: inclusive frame range and its items (item 0 is the label)."""

    start: int
    end: int
    items: tuple[str, ...]
    line: int  # 1-based line of the record's frame range in its file

    @property
    def text(self) -> str:
        return self.items[0]


@dataclass
class VideoRecord:
    """One annotated video; `frames` (png paths) or `video` (mp4) is set."""

    name: str
    task: str
    split: str  # train | stream | unknown | complex | eval (an evaluation video of no named division)
    path: Path  # <root>/<task>/<video>
    n_frames: int
    fps: float
    segments: list[tuple[int, int, str]]  # (start, end inclusive, command)
    frames: list[Path] | None = None
    video: Path | None = None
    actions: list[Segment] = field(default_factory=list)
    kb: list[Segment] = field(default_factory=list)
    boxes_path: Path | None = None
    manipulators: tuple[str, ...] = ()  # the agents in the scene (meta.json of `rsk synth`), acting or not

    @property
    def source(self) -> Path:
        """What a frame reader opens: the frames folder or the mp4 file."""
        return self.video if self.video is not None else self.path / self.name

    def command_at(self, frame: int) -> str | None:
        for a, b, text in self.segments:
            if a <= frame <= b:
                return text
        return None

    def load_boxes(self) -> list[dict]:
        """The per-frame ground truth (`rsk synth` output), validated; [] when the video has none."""
        return list(iter_boxes(self)) if self.boxes_path else []


@dataclass(frozen=True)
class ClipSample:
    """A window of L frames [start, end] labelled by the segment holding its last frame."""

    video: VideoRecord
    start: int
    end: int
    command: str


def task_split(task: str, video: str = "") -> str:
    """The split of a video from its task (and video) name: `eval` in the path marks evaluation."""
    if "eval" not in task and "eval" not in video:
        return "train"
    for name in EVAL_SPLITS:
        if task.endswith("_" + name) or video.endswith("_" + name):
            return name
    return "eval"


def _keep(split: str, split_filter: str | Callable[[str], bool] | None) -> bool:
    if split_filter is None:
        return True
    if callable(split_filter):
        return bool(split_filter(split))
    if split_filter == "eval":
        return split != "train"
    if split_filter not in ("train", *EVAL_SPLITS):
        raise UsageError(f"split filter {split_filter!r}: use train, eval, stream, unknown or complex")
    return split == split_filter


def read_records(path: Path, n_frames: int | None = None) -> list[Segment]:
    """Parse a semantics file of 3-line records: `start, end` / `item, item, ...` / blank."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror}); check the dataset folder") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not UTF-8 text; is this an annotation file?") from None
    out: list[Segment] = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        m = SPAN.match(lines[i])
        if not m:
            raise DatasetError(f"{path}:{i + 1}: expected '<start_frame>, <end_frame>', got {lines[i]!r}")
        start, end = int(m.group(1)), int(m.group(2))
        if start > end:
            raise DatasetError(f"{path}:{i + 1}: start frame {start} after end frame {end}")
        if n_frames is not None and end >= n_frames:
            raise DatasetError(f"{path}:{i + 1}: frames {start}-{end} beyond the video's {n_frames} frames")
        if i + 1 >= len(lines) or not lines[i + 1].strip():
            raise DatasetError(f"{path}:{i + 2}: missing the text line of the record starting at line {i + 1}")
        items = tuple(s.strip() for s in lines[i + 1].split(","))
        if not items[0]:
            raise DatasetError(f"{path}:{i + 2}: empty label (item 0)")
        if i + 2 < len(lines) and lines[i + 2].strip():
            raise DatasetError(f"{path}:{i + 3}: expected a blank line ending the record, got {lines[i + 2]!r}")
        if out and start <= out[-1].end:
            raise DatasetError(f"{path}:{i + 1}: frames {start}-{end} overlap the record at line {out[-1].line}"
                               f" ({out[-1].start}-{out[-1].end})")
        out.append(Segment(start, end, items, i + 1))
        i += 3
    return out


def _frames(folder: Path) -> list[Path]:
    found: dict[int, Path] = {}
    for p in folder.iterdir():
        m = RGB.match(p.name)
        if m:
            found[int(m.group(1))] = p
    if not found:
        raise DatasetError(f"{folder}: no <i>_rgb.png frames; expected the RS-RGBD frame folder")
    n = len(found)
    if max(found) != n - 1:
        missing = next(i for i in range(n + 1) if i not in found)
        raise DatasetError(f"{folder}: frame {missing}_rgb.png missing (frames must be numbered 0..N-1)")
    return [found[i] for i in range(n)]


def _mp4_frames(path: Path, meta: dict) -> int:
    if "n_frames" in meta:
        return int(meta["n_frames"])
    import cv2

    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    cap.release()
    if n <= 0:
        raise DatasetError(f"{path}: cannot read its frame count (not a video this OpenCV can decode?)")
    return n


def load_video(folder: Path, task: str | None = None) -> VideoRecord:
    """Read one video folder <root>/<task>/<video>."""
    name = folder.name
    task = task or folder.parent.name
    meta: dict = {}
    meta_path = folder / "meta.json"
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{meta_path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    frames_dir, mp4 = folder / name, folder / f"{name}.mp4"
    beside = folder.with_name(f"{name}.mp4")  # examples/pour.mp4 beside examples/pour/
    frames = video = None
    if frames_dir.is_dir():
        frames = _frames(frames_dir)
        n = len(frames)
    elif mp4.is_file() or beside.is_file():
        video = mp4 if mp4.is_file() else beside
        n = _mp4_frames(video, meta)
    else:
        raise DatasetError(f"{folder}: neither a frames folder {name}/ nor {name}.mp4; not an RS-RGBD video")
    sem = folder / "semantics"
    cmd = sem / "command.txt"
    if not cmd.is_file():
        raise DatasetError(f"{cmd}: missing; every RS-RGBD video has semantics/command.txt")
    commands = read_records(cmd, n)
    actions = read_records(sem / "action.txt", n) if (sem / "action.txt").is_file() else []
    kb = read_records(sem / "kb.txt", n) if (sem / "kb.txt").is_file() else []
    boxes = folder / "boxes.jsonl"
    return VideoRecord(
        name=name, task=task, split=str(meta.get("split") or task_split(task, name)), path=folder, n_frames=n,
        fps=float(meta.get("fps", RS_RGBD_FPS)), segments=[(s.start, s.end, s.text) for s in commands],
        frames=frames, video=video, actions=actions, kb=kb, boxes_path=boxes if boxes.is_file() else None,
        manipulators=tuple(str(m) for m in meta.get("manipulators") or ()))


def load_rsrgbd(root: str | Path, split_filter: str | Callable[[str], bool] | None = None) -> list[VideoRecord]:
    """Every video under an RS-RGBD root (or `rsk synth` output), sorted by task and name.

    `split_filter`: None (all), "train", "eval" (every evaluation video), "stream", "unknown",
    "complex", or a function of the split name.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder; give the RS-RGBD root (it holds one folder per task)")
    out = []
    for task in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        for folder in sorted(p for p in task.iterdir() if p.is_dir() and not p.name.startswith(".")):
            if not _keep(task_split(task.name, folder.name), split_filter):
                continue
            rec = load_video(folder, task.name)
            if _keep(rec.split, split_filter):
                out.append(rec)
    if not out and not any(p.is_dir() for p in root.iterdir()):
        raise DatasetError(f"{root}: no task folders; expected <root>/<task>/<video>/semantics/command.txt")
    return out


def iter_boxes(video: VideoRecord) -> Iterator[dict]:
    """Validated per-frame ground truth: one dict per frame, frames in order."""
    path = video.boxes_path
    if path is None:
        return
    i = -1
    with open(path, encoding="utf-8") as fh:
        for i, line in enumerate(fh):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as exc:
                raise DatasetError(f"{path}:{i + 1}: not valid JSON ({exc.msg})") from None
            if not isinstance(rec, dict) or rec.get("frame") != i:
                raise DatasetError(f"{path}:{i + 1}: expected an object with \"frame\": {i}")
            for key in ("objects", "manipulators"):
                items = rec.get(key)
                if not isinstance(items, list):
                    raise DatasetError(f"{path}:{i + 1}: \"{key}\" must be a list")
                for it in items:
                    b = it.get("box") if isinstance(it, dict) else None
                    if not (isinstance(b, list) and len(b) == 4 and b[0] <= b[2] and b[1] <= b[3]):
                        raise DatasetError(f"{path}:{i + 1}: a {key} entry lacks a box [x0, y0, x1, y1]")
            tb = rec.get("target_box")
            if tb is not None and not (isinstance(tb, list) and len(tb) == 4):
                raise DatasetError(f"{path}:{i + 1}: \"target_box\" must be null or [x0, y0, x1, y1]")
            yield rec
    if i + 1 != video.n_frames:
        raise DatasetError(f"{path}: {i + 1} lines for {video.n_frames} frames; one line per frame expected")


def clip_ends(n_frames: int, L: int = 30, tail: bool = False) -> list[int]:
    """Last frames of the stream sampler's clips: L-1, then every floor(L/2) frames (+ a forced tail)."""
    if L < 2:
        raise UsageError(f"clip length {L}: need at least 2 frames")
    stride = L // 2
    ends = list(range(L - 1, n_frames, stride))
    if tail and ends and ends[-1] != n_frames - 1:
        ends.append(n_frames - 1)
    return ends


def clip_samples(video: VideoRecord, L: int = 30, tail: bool = False) -> list[ClipSample]:
    """Training clips of a video as the authors sampled them: each labelled by the segment that
    contains its last frame; clips whose last frame lies outside every segment are dropped."""
    out = []
    for e in clip_ends(video.n_frames, L, tail):
        cmd = video.command_at(e)
        if cmd is not None:
            out.append(ClipSample(video, e - L + 1, e, cmd))
    return out


@dataclass(frozen=True)
class V2CRecord:
    """One IIT-V2C clip: its id, frame range in the source video, command and extracted frames."""

    clip_id: str
    start: int
    end: int
    command: str
    frames: tuple[Path, ...]
    line: int
    fps: float = IIT_V2C_FPS


def _numbered(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg")]

    def key(p: Path):
        digits = re.findall(r"\d+", p.stem)
        return (int(digits[-1]) if digits else -1, p.name)

    return sorted(files, key=key)


def load_iit_v2c(root: str | Path, split: str, frames_dir: str | Path | None = None) -> list[V2CRecord]:
    """IIT-V2C `train.txt` / `test.txt`: 4-line records (clip id, `start end`, command, blank), and a
    frames folder per clip under `frames_dir` (default: the first of <root>/frames, <root>/images,
    <root> holding a folder named after the first clip)."""
    root = Path(root)
    if split not in ("train", "test"):
        raise UsageError(f"IIT-V2C split {split!r}: use train or test")
    path = root / f"{split}.txt"
    if not path.is_file():
        raise DatasetError(f"{path}: missing; the IIT-V2C root holds train.txt and test.txt")
    lines = path.read_text(encoding="utf-8").splitlines()
    raw = []
    i = 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        clip = lines[i].strip()
        if " " in clip:
            raise DatasetError(f"{path}:{i + 1}: expected a clip id without spaces, got {clip!r}")
        if i + 1 >= len(lines):
            raise DatasetError(f"{path}:{i + 2}: record of {clip} ends early (needs 'start end' and a command)")
        parts = lines[i + 1].split()
        if len(parts) != 2 or not all(p.isdigit() for p in parts):
            raise DatasetError(f"{path}:{i + 2}: expected '<start> <end>' frame numbers, got {lines[i + 1]!r}")
        start, end = int(parts[0]), int(parts[1])
        if start > end:
            raise DatasetError(f"{path}:{i + 2}: start frame {start} after end frame {end}")
        if i + 2 >= len(lines) or not lines[i + 2].strip():
            raise DatasetError(f"{path}:{i + 3}: missing the command of clip {clip}")
        command = " ".join(lines[i + 2].split())
        if i + 3 < len(lines) and lines[i + 3].strip():
            raise DatasetError(f"{path}:{i + 4}: expected a blank line ending the record, got {lines[i + 3]!r}")
        raw.append((clip, start, end, command, i + 1))
        i += 4
    if not raw:
        return []
    if frames_dir is None:
        cands = [root / "frames", root / "images", root]
        frames_root = next((c for c in cands if (c / raw[0][0]).is_dir()), None)
        if frames_root is None:
            raise DatasetError(f"{path}:{raw[0][4]}: no frames folder for clip {raw[0][0]} under "
                               f"{', '.join(str(c) for c in cands)}; pass frames_dir")
    else:
        frames_root = Path(frames_dir)
    out = []
    for clip, start, end, command, line in raw:
        folder = frames_root / clip
        if not folder.is_dir():
            raise DatasetError(f"{path}:{line}: frames folder {folder} of clip {clip} missing")
        frames = _numbered(folder)
        if not frames:
            raise DatasetError(f"{path}:{line}: {folder} holds no .png/.jpg frames")
        out.append(V2CRecord(clip, start, end, command, tuple(frames), line))
    return out
