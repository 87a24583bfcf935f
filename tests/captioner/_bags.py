"""Small ROS 1 / ROS 2 bags of image messages, written with rosbags' own writers, for tests."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

T0 = 1_700_000_000  # seconds since the epoch of the first frame's header stamp
FPS = 30


def _frame(i: int, h: int = 48, w: int = 64) -> np.ndarray:
    """A frame whose pixels say which frame it is: R = i, G = column, B = row."""
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = i
    img[..., 1] = np.arange(w, dtype=np.uint8)[None, :]
    img[..., 2] = np.arange(h, dtype=np.uint8)[:, None]
    return img


def stamp_ns(i: int, stall_after: int | None = None, stall_ns: int = 0) -> int:
    """The header stamp of frame i: FPS frames a second from T0, and `stall_ns` more for every frame
    after `stall_after` (a camera that stopped sending for a while)."""
    late = stall_ns if stall_after is not None and i > stall_after else 0
    return T0 * 10**9 + i * 10**9 // FPS + late


def _header(ts, i: int, ns: int):
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    extra = {"seq": i} if "seq" in Header.__dataclass_fields__ else {}
    return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="camera", **extra)


def _image_msg(ts, i: int, encoding: str, rgb: np.ndarray, ns: int | None = None):
    Image = ts.types["sensor_msgs/msg/Image"]
    ns = stamp_ns(i) if ns is None else ns
    if encoding == "bgr8":
        data = rgb[..., ::-1]
    elif encoding == "mono8":
        data = rgb[..., :1]
    elif encoding == "16UC1":
        data = np.zeros(rgb.shape[:2] + (2,), np.uint8)
    else:
        data = rgb
    channels = data.shape[2]
    header = _header(ts, i, ns)
    return Image(
        header=header, height=rgb.shape[0], width=rgb.shape[1], encoding=encoding,
        is_bigendian=0, step=rgb.shape[1] * channels, data=np.ascontiguousarray(data).reshape(-1),
    ), ns


def _compressed_msg(ts, i: int, rgb: np.ndarray, fmt: str, ns: int | None = None):
    CompressedImage = ts.types["sensor_msgs/msg/CompressedImage"]
    ns = stamp_ns(i) if ns is None else ns
    ok, buf = cv2.imencode("." + fmt, rgb[..., ::-1])
    assert ok
    header = _header(ts, i, ns)
    return CompressedImage(header=header, format=fmt, data=buf.reshape(-1)), ns


def write_ros1(path: Path, topics: dict[str, str], n: int = 20) -> Path:
    """A ROS 1 bag; topics maps topic -> encoding ('rgb8', 'bgr8', 'mono8', '16UC1', 'jpeg', 'png')."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer1(path) as writer:
        conns = {}
        for topic, enc in topics.items():
            kind = "sensor_msgs/msg/CompressedImage" if enc in ("jpeg", "png") else "sensor_msgs/msg/Image"
            conns[topic] = writer.add_connection(topic, kind, typestore=ts)
        for i in range(n):
            for topic, enc in topics.items():
                msg, ns = (_compressed_msg(ts, i, _frame(i), enc) if enc in ("jpeg", "png")
                           else _image_msg(ts, i, enc, _frame(i)))
                writer.write(conns[topic], ns + 5_000_000, ts.serialize_ros1(msg, conns[topic].msgtype))
    return path


def write_ros2(path: Path, encoding: str = "rgb8", storage=StoragePlugin.SQLITE3, n: int = 20,
               stall_after: int | None = None, stall: float = 0.0) -> Path:
    """A ROS 2 bag of n frames; with `stall_after`, the frames after it are stamped `stall` seconds late."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    kind = "sensor_msgs/msg/CompressedImage" if encoding in ("jpeg", "png") else "sensor_msgs/msg/Image"
    with Writer2(path, version=9, storage_plugin=storage) as writer:
        conn = writer.add_connection("/camera/color/image_raw", kind, typestore=ts)
        for i in range(n):
            stamp = stamp_ns(i, stall_after, int(stall * 10**9))
            msg, ns = (_compressed_msg(ts, i, _frame(i), encoding, stamp) if encoding in ("jpeg", "png")
                       else _image_msg(ts, i, encoding, _frame(i), stamp))
            writer.write(conn, ns + 5_000_000, ts.serialize_cdr(msg, kind))
    return path
