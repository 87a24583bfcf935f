"""Frame sources (video file, GIF, image sequence, camera, RS-RGBD frame folder) and the clip sampler.

    for clip in clips(open_source("examples/pour.mp4"), L=30, tail=True): ...   # ends at 29, 44, 59, ...

Every source yields `Frame`s with RGB images and stream-relative seconds. Sources are read ahead
by a background thread, so decoding overlaps the backbone. A file is read with back-pressure (never
a dropped frame); a camera is read by a thread that never waits for the consumer and, only when
asked to run in real time, drops the oldest frames it holds instead of queueing them without end.
"""
from __future__ import annotations

import collections
import dataclasses
import glob as globlib
import os
import queue
import re
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

import numpy as np

from rsk.captioner.frames import Frame
from rsk.errors import VideoError

DEFAULT_FPS = 30.0  # RS-RGBD frame folders and image sequences carry no rate; the dataset is 30 fps
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"}
BAG_SUFFIXES = {".bag", ".mcap", ".db3"}
_RGB_NAME = re.compile(r"^(\d+)_rgb\.png$")


class HasIndex(Protocol):
    index: int


T = TypeVar("T", bound=HasIndex)


@dataclass(frozen=True)
class Clip(Generic[T]):
    """A window of consecutive stream items (frames, or frames with their features); `end` inclusive."""

    start: int
    end: int
    frames: tuple[T, ...]


def clips(frames: Iterable[T], L: int = 30, tail: bool = False) -> Iterator[Clip[T]]:
    """The authors' sampler: a clip when the window of L first fills, then every floor(L/2) new items.

    With L = 30 the clips end at items 29, 44, 59, ...; `tail` adds one clip of the last (up to L)
    items when some arrived after the last clip (or the stream was shorter than L). Items need an
    `index` (the frame number the clip's range reports). Only L items are held at any time.
    """
    if L < 1:
        raise ValueError(f"window L must be at least 1, got {L}")
    stride = max(1, L // 2)
    window: collections.deque[T] = collections.deque(maxlen=L)
    since = 0  # items arrived after the last emitted clip
    emitted = False
    for item in frames:
        window.append(item)
        since += 1
        if len(window) == L and (not emitted or since >= stride):
            yield Clip(window[0].index, window[-1].index, tuple(window))
            emitted, since = True, 0
    if tail and window and since > 0:
        yield Clip(window[0].index, window[-1].index, tuple(window))


WAIT_SLICE = 0.2  # seconds the consumer waits for a frame before it runs pending signal handlers


class FrameSource:
    """An iterable of `Frame`s with `.fps`, `.name` and, when known, `.frame_count`; use once.

    Subclasses implement `_frames()`; iteration runs it in a reader thread feeding a queue.
    """

    name: str = "frames"
    fps: float = DEFAULT_FPS
    frame_count: int | None = None
    live: bool = False  # a camera: the reader never blocks; drops only with realtime=True

    def __init__(self, realtime: bool = False, prefetch: int = 32):
        self.realtime = realtime
        self.prefetch = prefetch
        self.dropped = 0  # frames thrown away because the consumer fell behind (realtime only)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _frames(self) -> Iterator[Frame]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _release(self) -> None:
        """Free the device or file handle; called once, from the reader thread, when it ends."""

    def __iter__(self) -> Iterator[Frame]:
        if self._thread is not None:
            raise VideoError(f"{self.name}: a frame source can be read only once; open it again")
        # A camera without realtime keeps every frame (unbounded queue) so that capture never blocks;
        # with realtime the queue holds the newest `prefetch` frames. A file blocks when full.
        maxsize = 0 if (self.live and not self.realtime) else self.prefetch
        q: queue.Queue = queue.Queue(maxsize=maxsize)
        done = object()
        self._thread = threading.Thread(target=self._read, args=(q, done), name=f"rsk-read-{self.name}", daemon=True)
        self._thread.start()
        try:
            while True:
                try:  # in slices: a Ctrl-C or SIGTERM the kernel handed to the reader thread runs its
                    # handler here within WAIT_SLICE, not only when a stalled camera sends its next frame
                    item = q.get(timeout=WAIT_SLICE)
                except queue.Empty:
                    continue
                if item is done:
                    return
                if isinstance(item, BaseException):
                    raise item
                yield item
        finally:
            self.close()

    def _put(self, q: queue.Queue, item: Any) -> bool:
        """Hand one frame over; False when the consumer has gone away."""
        if self.realtime:
            while True:
                try:
                    q.put_nowait(item)
                    return True
                except queue.Full:
                    try:
                        q.get_nowait()
                        self.dropped += 1
                    except queue.Empty:
                        pass
        while not self._stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _read(self, q: queue.Queue, done: object) -> None:
        pace = self.realtime and not self.live  # a file in real time: frames come at the file's rate
        start = time.perf_counter()
        try:
            for frame in self._frames():
                if pace:
                    delay = start + frame.t - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    frame = dataclasses.replace(frame, captured=time.perf_counter())
                if self._stop.is_set() or not self._put(q, frame):
                    break
        except BaseException as exc:  # handed to the consumer, which raises it in its own thread
            self._force(q, exc)
        finally:
            self._release()
            self._force(q, done)

    def _force(self, q: queue.Queue, item: Any) -> None:
        while not self._stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return
            except queue.Full:
                if self.realtime:
                    try:
                        q.get_nowait()
                    except queue.Empty:
                        pass

    def close(self) -> None:
        """Stop the reader thread (it releases the file or camera); safe to call twice."""
        self._stop.set()
        if self._thread is None:  # never read: no thread will release the handle
            self._thread = threading.current_thread()
            self._release()
        elif self._thread is not threading.current_thread():
            self._thread.join(timeout=5)

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _cv2():
    # FFmpeg's own log lines ("moov atom not found") would follow rsk's one-line error; the error
    # says the same in words. The variable is read when OpenCV's FFmpeg backend first loads.
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import cv2

    return cv2


class VideoFileSource(FrameSource):
    """A video file OpenCV's FFmpeg can decode: mp4, avi, mkv, webm, GIF, ..."""

    def __init__(self, path: Path, fps: float | None = None, **kw: Any):
        super().__init__(**kw)
        cv2 = _cv2()
        self.path = Path(path)
        self.name = str(path)
        if self.path.stat().st_size == 0:
            raise VideoError(f"{path}: the file is empty (a zero-length video); record or copy it again")
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise VideoError(
                f"{path}: cannot decode this video (not a video, truncated, or a codec this OpenCV build lacks); "
                "re-encode it, e.g. `ffmpeg -i IN -c:v mpeg4 OUT.mp4`"
            )
        ok, first = cap.read()
        if not ok or first is None:
            cap.release()
            raise VideoError(f"{path}: the video has no decodable frames (zero length or corrupt); check the file")
        rate = cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (rate if rate and rate > 0 and np.isfinite(rate) else DEFAULT_FPS))
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.frame_count = count if count > 0 else None
        self._cap, self._first = cap, first

    def _frames(self) -> Iterator[Frame]:
        cv2 = _cv2()
        bgr, index = self._first, 0
        self._first = None
        while bgr is not None:
            yield Frame(index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), index / self.fps)
            index += 1
            ok, bgr = self._cap.read()
            if not ok:
                bgr = None

    def _release(self) -> None:
        self._cap.release()


class ImageSequenceSource(FrameSource):
    """Still images in natural order (`frame2.png` before `frame10.png`), read at a nominal rate."""

    def __init__(self, paths: list[Path], name: str, fps: float | None = None, **kw: Any):
        super().__init__(**kw)
        self.paths, self.name = paths, name
        self.fps = float(fps or DEFAULT_FPS)
        self.frame_count = len(paths)

    def _frames(self) -> Iterator[Frame]:
        cv2 = _cv2()
        for index, path in enumerate(self.paths):
            bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if bgr is None:
                raise VideoError(f"{path}: cannot decode this image (corrupt or not an image); replace or remove it")
            yield Frame(index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), index / self.fps)


class RGBDFolderSource(ImageSequenceSource):
    """An RS-RGBD frame folder: `<video>/<i>_rgb.png`, i = 0..N-1 contiguous (depth files ignored)."""

    def __init__(self, folder: Path, fps: float | None = None, **kw: Any):
        numbered = {}
        for path in folder.iterdir():
            match = _RGB_NAME.match(path.name)
            if match:
                numbered[int(match.group(1))] = path
        if not numbered:
            raise VideoError(f"{folder}: no <i>_rgb.png frames in this folder; point at the RS-RGBD <video> folder")
        missing = sorted(set(range(max(numbered) + 1)) - set(numbered))
        if missing:
            raise VideoError(
                f"{folder}: frame {missing[0]}_rgb.png is missing (frames must run 0..N-1 without gaps); restore it"
            )
        super().__init__([numbered[i] for i in range(len(numbered))], name=str(folder), fps=fps, **kw)


class CameraSource(FrameSource):
    """A camera by index, read continuously in its own thread; frames carry the wall clock."""

    live = True

    def __init__(self, index: int, fps: float | None = None, capture: Any = None, **kw: Any):
        super().__init__(**kw)
        cv2 = _cv2()
        self.name = f"camera {index}"
        cap = capture if capture is not None else cv2.VideoCapture(index)
        if not cap.isOpened():
            raise VideoError(f"camera {index} did not open (not connected, busy, or no permission); try another index")
        rate = cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (rate if rate and rate > 0 and np.isfinite(rate) else DEFAULT_FPS))
        self._cap = cap

    def _frames(self) -> Iterator[Frame]:
        cv2 = _cv2()
        start, index = time.perf_counter(), 0
        while not self._stop.is_set():
            ok, bgr = self._cap.read()
            if not ok:
                if index == 0:
                    raise VideoError(f"{self.name}: opened but delivered no frame; check the device")
                return
            now = time.perf_counter()
            yield Frame(index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), now - start, datetime.now(timezone.utc), now)
            index += 1

    def _release(self) -> None:
        self._cap.release()


def _natural_key(path: Path) -> list[Any]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def _images_in(folder: Path) -> list[Path]:
    return sorted((p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key)


def open_source(
    spec: str | int | Path, fps: float | None = None, realtime: bool = False, topic: str | None = None, **kw: Any
) -> FrameSource:
    """Open what SPEC names: a camera index (`0`), a video or GIF, a glob of images (`'frames/*.png'`),
    an RS-RGBD frame folder (`<video>/<i>_rgb.png`, or the `<video>` folder above it), a folder of
    images, or a ROS / RealSense bag (rsk.captioner.bags; `topic` picks the image topic).
    Raises VideoError naming the problem and what to do.
    """
    if isinstance(spec, int) or (isinstance(spec, str) and spec.isdigit()):
        return CameraSource(int(spec), fps=fps, realtime=realtime, **kw)
    text = str(spec)
    if any(ch in text for ch in "*?[") and not Path(text).exists():
        paths = sorted((Path(p) for p in globlib.glob(text)), key=_natural_key)
        paths = [p for p in paths if p.is_file()]
        if not paths:
            raise VideoError(f"{text}: no file matches this pattern; check the path and quote the pattern")
        return ImageSequenceSource(paths, name=text, fps=fps, realtime=realtime, **kw)
    path = Path(text)
    if not path.exists():
        raise VideoError(f"{path}: no such file or directory")
    if path.suffix.lower() in BAG_SUFFIXES or (path / "metadata.yaml").is_file():
        from rsk.captioner.bags import BagSource  # rosbags is imported only for a bag

        bag = BagSource(path, topic=topic)
        if fps:  # the clips' lengths follow it; each frame keeps its header stamp
            bag.fps = float(fps)
        return bag
    if path.is_dir():
        inner = path / path.name  # RS-RGBD: <task>/<video>/<video>/<i>_rgb.png beside <video>/semantics/
        for folder in (path, inner):
            if folder.is_dir() and any(_RGB_NAME.match(p.name) for p in folder.iterdir()):
                return RGBDFolderSource(folder, fps=fps, realtime=realtime, **kw)
        images = _images_in(path)
        if not images:
            raise VideoError(f"{path}: the folder holds no <i>_rgb.png frames and no images")
        return ImageSequenceSource(images, name=str(path), fps=fps, realtime=realtime, **kw)
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSequenceSource([path], name=str(path), fps=fps, realtime=realtime, **kw)
    return VideoFileSource(path, fps=fps, realtime=realtime, **kw)
