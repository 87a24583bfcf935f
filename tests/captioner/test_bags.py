"""ROS 1 / ROS 2 bags written with rosbags' own writers, read back as frame sources."""
from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from rsk.captioner.bags import BagSource, image_topics, is_bag
from rsk.errors import VideoError

T0 = 1_700_000_000  # seconds since the epoch of the first frame's header stamp
FPS = 30


def _frame(i: int, h: int = 48, w: int = 64) -> np.ndarray:
    """A frame whose pixels say which frame it is: R = i, G = column, B = row."""
    img = np.zeros((h, w, 3), np.uint8)
    img[..., 0] = i
    img[..., 1] = np.arange(w, dtype=np.uint8)[None, :]
    img[..., 2] = np.arange(h, dtype=np.uint8)[:, None]
    return img


def _header(ts, i: int, ns: int):
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    extra = {"seq": i} if "seq" in Header.__dataclass_fields__ else {}
    return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="camera", **extra)


def _image_msg(ts, i: int, encoding: str, rgb: np.ndarray):
    Image = ts.types["sensor_msgs/msg/Image"]
    ns = T0 * 10**9 + i * 10**9 // FPS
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


def _compressed_msg(ts, i: int, rgb: np.ndarray, fmt: str):
    CompressedImage = ts.types["sensor_msgs/msg/CompressedImage"]
    ns = T0 * 10**9 + i * 10**9 // FPS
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


def write_ros2(path: Path, encoding: str = "rgb8", storage=StoragePlugin.SQLITE3, n: int = 20) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    kind = "sensor_msgs/msg/CompressedImage" if encoding in ("jpeg", "png") else "sensor_msgs/msg/Image"
    with Writer2(path, version=9, storage_plugin=storage) as writer:
        conn = writer.add_connection("/camera/color/image_raw", kind, typestore=ts)
        for i in range(n):
            msg, ns = (_compressed_msg(ts, i, _frame(i), encoding) if encoding in ("jpeg", "png")
                       else _image_msg(ts, i, encoding, _frame(i)))
            writer.write(conn, ns + 5_000_000, ts.serialize_cdr(msg, kind))
    return path


def _check_frames(source: BagSource, n: int, lossless: bool = True) -> None:
    frames = list(source)
    assert [f.index for f in frames] == list(range(n))
    for f in frames:
        assert f.image.shape == (48, 64, 3) and f.image.dtype == np.uint8
        if lossless:
            assert np.array_equal(f.image, _frame(f.index)) or np.array_equal(
                f.image[..., 0], f.image[..., 1]
            )  # mono8 comes back grey
    stamps = [f.wallclock for f in frames]
    assert stamps[0] == datetime.fromtimestamp(T0, tz=timezone.utc)
    assert frames[-1].t == pytest.approx((n - 1) / FPS, abs=1e-6)
    assert source.fps == pytest.approx(FPS, rel=0.05)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8"])
def test_ros1_raw_images_decode_with_header_stamps(tmp_path, encoding):
    bag = write_ros1(tmp_path / "rec.bag", {"/camera/image_raw": encoding})
    assert is_bag(bag)
    _check_frames(BagSource(bag), 20)


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_ros1_compressed_images(tmp_path, fmt):
    bag = write_ros1(tmp_path / "rec.bag", {"/camera/image_raw/compressed": fmt})
    frames = list(BagSource(bag))
    assert len(frames) == 20
    tolerance = 0 if fmt == "png" else 12
    assert np.abs(frames[7].image.astype(int) - _frame(7)).mean() <= tolerance


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_ros2_bags_in_both_storages(tmp_path, storage):
    bag = write_ros2(tmp_path / "rec2", storage=storage)
    assert is_bag(bag)
    _check_frames(BagSource(bag), 20)
    inner = next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    assert len(list(BagSource(inner))) == 20  # pointing at the storage file works too


def test_realsense_layout_picks_colour_and_ignores_depth(tmp_path):
    bag = write_ros1(tmp_path / "d435i.bag", {
        "/device_0/sensor_0/Depth_0/image/data": "16UC1",
        "/device_0/sensor_1/Color_0/image/data": "rgb8",
    })
    source = BagSource(bag)
    assert source.topic.topic == "/device_0/sensor_1/Color_0/image/data"
    _check_frames(source, 20)


def test_several_colour_topics_ask_for_one(tmp_path):
    bag = write_ros1(tmp_path / "two.bag", {"/left/image_raw": "rgb8", "/right/image_raw": "rgb8"})
    with pytest.raises(VideoError, match=r"several image topics, pick one with --topic: /left/image_raw"):
        BagSource(bag)
    assert BagSource(bag, topic="/right/image_raw").topic.topic == "/right/image_raw"


def test_missing_topic_lists_the_image_topics(tmp_path):
    bag = write_ros1(tmp_path / "rec.bag", {"/camera/image_raw": "rgb8"})
    with pytest.raises(VideoError, match=r"no image topic '/nope'; image topics are: /camera/image_raw \(Image, 20 msgs\)"):
        BagSource(bag, topic="/nope")
    assert [t.topic for t in image_topics(bag)] == ["/camera/image_raw"]


def test_unsupported_encoding_is_one_line(tmp_path):
    bag = write_ros1(tmp_path / "depth.bag", {"/camera/depth": "16UC1"})
    with pytest.raises(VideoError, match=r"encoding '16UC1' is not supported"):
        list(BagSource(bag, topic="/camera/depth"))


def test_truncated_bag_is_reported(tmp_path):
    bag = write_ros1(tmp_path / "rec.bag", {"/camera/image_raw": "rgb8"}, n=40)
    data = bag.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(VideoError, match="truncated"):
        list(BagSource(cut))


def test_missing_bag(tmp_path):
    with pytest.raises(VideoError, match="no such bag"):
        BagSource(tmp_path / "nope.bag")
