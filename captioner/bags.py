"""ROS 1 bags, ROS 2 bags (sqlite3 and mcap) and RealSense `.bag` recordings as frame sources.

    source = BagSource("recording.bag", topic="/camera/color/image_raw")
    for frame in source: ...   # Frame(index, RGB image, t seconds from the first frame, wall clock)

Read with the pure-Python `rosbags` package, so no ROS installation is needed. Message header stamps
(the capture time) become the frames' wall-clock times; the bag's own log time is the fallback when
a driver leaves the header empty.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from rsk.captioner.frames import Frame
from rsk.errors import VideoError

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
RAW_ENCODINGS = ("rgb8", "bgr8", "mono8", "rgba8", "bgra8")
# RealSense recordings carry depth and infrared beside colour; those never caption.
NOT_COLOUR = re.compile(r"depth|infra|(^|/)ir(_|/|$)|confidence", re.I)
BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def is_bag(path: str | Path) -> bool:
    """A ROS 1 / RealSense `.bag`, a ROS 2 storage file, or a ROS 2 bag folder."""
    path = Path(path)
    return path.suffix.lower() in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").exists())


@dataclass(frozen=True)
class ImageTopic:
    topic: str
    msgtype: str
    count: int


def _bag_path(path: Path) -> Path:
    # rosbags opens a ROS 2 bag by its folder; a user may well point at the .db3/.mcap inside it.
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        return path.parent
    return path


def _open_reader(path: Path):
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise VideoError(f"{path}: no such bag file or folder")
    reader = AnyReader([_bag_path(path)])
    try:
        reader.open()
    except Exception as exc:  # rosbags raises its own errors and struct errors on damaged files
        raise VideoError(
            f"{path}: cannot read the bag, it is truncated or not a ROS bag ({exc}); "
            "re-record it or run `rosbag reindex` on a ROS 1 bag"
        ) from exc
    return reader


def image_topics(path: str | Path) -> list[ImageTopic]:
    """The image topics of a bag with their message counts."""
    reader = _open_reader(Path(path))
    try:
        return _image_topics(reader)
    finally:
        reader.close()


def _image_topics(reader) -> list[ImageTopic]:
    counts: dict[tuple[str, str], int] = {}
    for conn in reader.connections:
        if conn.msgtype in IMAGE_TYPES:
            key = (conn.topic, conn.msgtype)
            counts[key] = counts.get(key, 0) + conn.msgcount
    return [ImageTopic(t, m, n) for (t, m), n in sorted(counts.items())]


def choose_topic(path: Path, topics: list[ImageTopic], topic: str | None) -> ImageTopic:
    """The topic asked for, or the one colour image topic; otherwise an error that lists them."""
    listing = ", ".join(f"{t.topic} ({t.msgtype.rsplit('/', 1)[-1]}, {t.count} msgs)" for t in topics)
    if not topics:
        raise VideoError(f"{path}: the bag has no sensor_msgs Image or CompressedImage topic")
    if topic is not None:
        for candidate in topics:
            if candidate.topic == topic:
                return candidate
        raise VideoError(f"{path}: no image topic {topic!r}; image topics are: {listing}")
    colour = [t for t in topics if not NOT_COLOUR.search(t.topic)]
    if len(colour) == 1:
        return colour[0]
    raise VideoError(f"{path}: several image topics, pick one with --topic: {listing}")


def decode_image(msg, msgtype: str, topic: str) -> np.ndarray:
    """An Image or CompressedImage message as an (H, W, 3) uint8 RGB array."""
    if msgtype.endswith("CompressedImage"):
        buffer = np.frombuffer(bytes(msg.data), dtype=np.uint8)
        bgr = cv2.imdecode(buffer, cv2.IMREAD_COLOR)
        if bgr is None:
            raise VideoError(
                f"{topic}: compressed image format {msg.format!r} could not be decoded "
                "(jpeg and png are supported)"
            )
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    encoding = msg.encoding.lower()
    if encoding not in RAW_ENCODINGS:
        raise VideoError(
            f"{topic}: image encoding {msg.encoding!r} is not supported "
            f"(supported: {', '.join(RAW_ENCODINGS)}, jpeg, png); pick the colour topic with --topic"
        )
    channels = 1 if encoding == "mono8" else (4 if encoding.endswith("a8") else 3)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if data.size < msg.height * msg.step or msg.step < msg.width * channels:
        raise VideoError(f"{topic}: image message shorter than its height x step; the bag is damaged")
    rows = data[: msg.height * msg.step].reshape(msg.height, msg.step)
    image = rows[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
    conversion = {
        "rgb8": None,
        "bgr8": cv2.COLOR_BGR2RGB,
        "mono8": cv2.COLOR_GRAY2RGB,
        "rgba8": cv2.COLOR_RGBA2RGB,
        "bgra8": cv2.COLOR_BGRA2RGB,
    }[encoding]
    return np.ascontiguousarray(image) if conversion is None else cv2.cvtColor(image, conversion)


def _stamp_ns(msg, logtime: int) -> int:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is not None:
        ns = int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))
        if ns > 0:
            return ns
    return logtime


RATE_FRAMES = 30  # log-time gaps read to tell the camera's frame rate


class BagSource:
    """Frames of one image topic of a bag, in recording order."""

    def __init__(self, path: str | Path, topic: str | None = None):
        self.path = Path(path)
        reader = _open_reader(self.path)
        try:
            self.topic = choose_topic(self.path, _image_topics(reader), topic)
            conns = [c for c in reader.connections if c.topic == self.topic.topic]
            span_ns = max(reader.duration, 1)
            # The camera's rate: the median gap of the first log times (a stall or a drop later in the
            # recording does not make the camera slower); the header stamps give each frame's exact time.
            gaps, last = [], None
            for _, logtime, _ in reader.messages(connections=conns):
                if last is not None and logtime > last:
                    gaps.append(logtime - last)
                last = logtime
                if len(gaps) >= RATE_FRAMES:
                    break
        finally:
            reader.close()
        self.name = f"{self.path.name}:{self.topic.topic}"
        self._connections = len(conns)
        count = self.topic.count
        if gaps:
            self.fps = 1e9 / float(sorted(gaps)[len(gaps) // 2])
        else:
            self.fps = (count - 1) / (span_ns / 1e9) if count > 1 else 30.0

    def __iter__(self) -> Iterator[Frame]:
        reader = _open_reader(self.path)
        try:
            conns = [c for c in reader.connections if c.topic == self.topic.topic]
            first_ns: int | None = None
            index = 0
            try:
                for conn, logtime, raw in reader.messages(connections=conns):
                    msg = reader.deserialize(raw, conn.msgtype)
                    stamp = _stamp_ns(msg, logtime)
                    first_ns = stamp if first_ns is None else first_ns
                    yield Frame(
                        index=index,
                        image=decode_image(msg, conn.msgtype, self.topic.topic),
                        t=(stamp - first_ns) / 1e9,
                        wallclock=datetime.fromtimestamp(stamp / 1e9, tz=timezone.utc),
                    )
                    index += 1
            except VideoError:
                raise
            except Exception as exc:
                raise VideoError(
                    f"{self.path}: bag ends or breaks after {index} frames of {self.topic.topic} ({exc}); "
                    "the recording is truncated"
                ) from exc
        finally:
            reader.close()
