"""ROS 1 / ROS 2 bags written with rosbags' own writers, read back as frame sources."""
from __future__ import annotations

from datetime import datetime, timezone

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin

from rsk.captioner.bags import BagSource, image_topics, is_bag
from rsk.errors import VideoError
from tests.captioner._bags import FPS, T0, _frame, write_ros1, write_ros2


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


def test_a_stall_does_not_make_the_camera_slower(tmp_path):
    """The frame rate is the camera's (the median gap of the first frames), not frames over the
    recording's length: a 2 s stall in 60 frames at 30 fps would otherwise read as 15 fps, and the
    captioner would cut clips for a 15 fps camera (Captioner.window_for)."""
    source = BagSource(write_ros2(tmp_path / "stall", n=60, stall_after=39, stall=2.0))
    assert source.fps == pytest.approx(FPS, rel=0.05)
    assert (source.topic.count - 1) / (59 / FPS + 2.0) < 0.6 * FPS  # what the old estimate said
