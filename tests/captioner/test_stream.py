"""Clip sampling and frame sources: boundaries, tail clip, each source kind, bad inputs."""
from __future__ import annotations

import gc
import time
import weakref
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from rsk.captioner.stream import (
    CameraSource,
    Frame,
    ImageSequenceSource,
    RGBDFolderSource,
    VideoFileSource,
    clips,
    open_source,
)
from rsk.errors import VideoError

from ._media import frame_image, write_gif, write_rgbd_folder, write_video


@dataclass
class Item:
    index: int


def items(n: int) -> list[Item]:
    return [Item(i) for i in range(n)]


@pytest.mark.parametrize(
    "n, tail, ends",
    [
        (29, False, []),
        (30, False, [29]),
        (44, False, [29]),
        (45, False, [29, 44]),
        (75, False, [29, 44, 59, 74]),
        (75, True, [29, 44, 59, 74]),  # the stream ends on a clip: no tail clip
        (80, True, [29, 44, 59, 74, 79]),
        (10, True, [9]),  # shorter than a window: one short tail clip
        (0, True, []),
    ],
)
def test_clip_ends_follow_the_authors_sampler(n, tail, ends):
    got = list(clips(items(n), L=30, tail=tail))
    assert [c.end for c in got] == ends
    for c in got:
        assert len(c.frames) == min(30, n)
        assert c.start == c.frames[0].index and c.end == c.frames[-1].index
        assert [f.index for f in c.frames] == list(range(c.start, c.end + 1))


def test_tail_clip_is_the_last_full_window():
    last = list(clips(items(80), L=30, tail=True))[-1]
    assert (last.start, last.end) == (50, 79)


def test_odd_window_strides_by_floor_half():
    assert [c.end for c in clips(items(11), L=5)] == [4, 6, 8, 10]


def test_clip_range_reports_frame_numbers_not_positions():
    # frames dropped by a real-time camera leave gaps in the indices; the range says which frames
    sparse = [Item(i * 2) for i in range(30)]
    (clip,) = clips(sparse, L=30)
    assert (clip.start, clip.end) == (0, 58)


def test_sampler_holds_only_one_window():
    alive: set[int] = set()
    peak = 0

    class Tracked:
        def __init__(self, i):
            self.index = i
            alive.add(i)
            weakref.finalize(self, alive.discard, i)

    def stream():
        nonlocal peak
        for i in range(600):
            gc.collect() if i % 100 == 0 else None
            peak = max(peak, len(alive))
            yield Tracked(i)

    n = 0
    for clip in clips(stream(), L=30):
        n += 1
        del clip
    assert n == 1 + (600 - 30) // 15
    assert peak <= 31


def test_video_file_frames_are_rgb_and_timed(tmp_path: Path):
    path = write_video(tmp_path / "v.mp4", n=40, fps=25)
    source = open_source(path)
    assert isinstance(source, VideoFileSource)
    assert source.fps == pytest.approx(25)
    assert source.frame_count == 40
    frames = list(source)
    assert [f.index for f in frames] == list(range(40))
    assert frames[10].t == pytest.approx(10 / 25)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8
    # the moving square is yellow (R, G high, B low) in RGB order
    square = frames[0].image[16:28, 0:12].reshape(-1, 3).mean(0)
    assert square[0] > 200 and square[1] > 200 and square[2] < 100


def test_gif_is_a_video(tmp_path: Path):
    frames = list(open_source(write_gif(tmp_path / "a.gif", n=35)))
    assert len(frames) == 35
    assert frames[0].image.shape == (48, 64, 3)


def test_image_glob_and_folder_in_natural_order(tmp_path: Path):
    for i in (0, 1, 2, 10):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), frame_image(i))
    src = open_source(str(tmp_path / "f*.png"), fps=10)
    assert isinstance(src, ImageSequenceSource)
    assert [p.name for p in src.paths] == ["f0.png", "f1.png", "f2.png", "f10.png"]
    frames = list(src)
    assert frames[3].t == pytest.approx(0.3)
    assert [p.name for p in open_source(tmp_path).paths] == ["f0.png", "f1.png", "f2.png", "f10.png"]


def test_rgbd_frame_folder_inner_and_outer(tmp_path: Path):
    video = write_rgbd_folder(tmp_path / "wam_pour_1", n=12)
    for spec in (video, video / video.name):
        src = open_source(spec)
        assert isinstance(src, RGBDFolderSource)
        assert src.fps == 30.0 and src.frame_count == 12
        frames = list(src)
        assert [f.index for f in frames] == list(range(12))
        np.testing.assert_allclose(frames[5].image.astype(int), frame_image(5).astype(int), atol=1)


def test_rgbd_folder_with_a_gap_names_the_missing_frame(tmp_path: Path):
    video = write_rgbd_folder(tmp_path / "v", n=6)
    (video / "v" / "3_rgb.png").unlink()
    with pytest.raises(VideoError, match="3_rgb.png is missing"):
        open_source(video)


def test_camera_thread_keeps_every_frame_unless_realtime(tmp_path: Path):
    # A real cv2.VideoCapture on a file stands in for the device: the reader thread is the same code.
    path = write_video(tmp_path / "cam.mp4", n=60)
    cam = CameraSource(0, capture=cv2.VideoCapture(str(path)))
    frames = list(cam)
    assert len(frames) == 60 and cam.dropped == 0
    assert all(f.wallclock is not None for f in frames)
    assert all(b.t >= a.t for a, b in zip(frames, frames[1:]))


def test_camera_in_realtime_drops_oldest_when_consumer_lags(tmp_path: Path):
    path = write_video(tmp_path / "cam.mp4", n=200)
    cam = CameraSource(0, capture=cv2.VideoCapture(str(path)), realtime=True, prefetch=4)
    got = []
    for f in cam:
        got.append(f.index)
        time.sleep(0.01)
    assert cam.dropped > 0
    assert len(got) + cam.dropped == 200
    assert got == sorted(got) and got[-1] == 199  # order kept, newest frames survive


def test_a_source_reads_once(tmp_path: Path):
    src = open_source(write_video(tmp_path / "v.mp4", n=3))
    list(src)
    with pytest.raises(VideoError, match="only once"):
        list(src)


def test_missing_file():
    with pytest.raises(VideoError, match="no such file"):
        open_source("does/not/exist.mp4")


def test_undecodable_video(tmp_path: Path):
    bad = tmp_path / "noise.mp4"
    bad.write_bytes(np.random.default_rng(0).integers(0, 255, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(VideoError, match="cannot decode"):
        open_source(bad)


def test_zero_length_video(tmp_path: Path):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(VideoError, match="zero-length"):
        open_source(empty)


def test_video_without_frames(tmp_path: Path):
    path = write_video(tmp_path / "none.mp4", n=0)
    with pytest.raises(VideoError) as err:
        open_source(path)
    assert "\n" not in str(err.value)


def test_camera_that_does_not_open():
    with pytest.raises(VideoError, match="camera 97 did not open"):
        open_source("97")


def test_glob_without_match(tmp_path: Path):
    with pytest.raises(VideoError, match="no file matches"):
        open_source(str(tmp_path / "*.png"))


def test_undecodable_image_in_a_sequence(tmp_path: Path):
    cv2.imwrite(str(tmp_path / "0.png"), frame_image(0))
    (tmp_path / "1.png").write_bytes(b"not a png")
    with pytest.raises(VideoError, match="1.png: cannot decode"):
        list(open_source(tmp_path))


def test_frame_is_the_contract_dataclass():
    f = Frame(3, frame_image(3), 0.1)
    assert (f.index, f.t, f.wallclock) == (3, 0.1, None)


TGKILL = {"x86_64": 234, "aarch64": 131}.get(__import__("os").uname().machine)  # signals one thread


@pytest.mark.skipif(TGKILL is None or not Path("/proc/self/task").exists(), reason="needs Linux's tgkill and /proc")
def test_a_ctrl_c_handed_to_the_reader_thread_stops_a_stalled_source():
    """The kernel hands Ctrl-C or SIGTERM to any thread of the process. One that lands on the reader
    thread only trips Python's flag; a consumer blocked in the frame queue ran the handler only when the
    next frame came, so a camera that stopped sending could not be stopped. Sent here to the reader."""
    import ctypes
    import signal
    import subprocess
    import sys

    code = ("import sys, time\n"
            "from rsk.captioner.stream import FrameSource\n"
            "class Stalled(FrameSource):\n"
            "    live = True\n"
            "    def _frames(self):\n"
            "        import threading\n"
            "        print('reader', threading.get_native_id(), flush=True)\n"
            "        while True:\n"
            "            time.sleep(0.05)\n"
            "            if False:\n"
            "                yield None\n"
            "print('ready', flush=True)\n"
            "try:\n"
            "    for _ in Stalled():\n"
            "        pass\n"
            "except KeyboardInterrupt:\n"
            "    print('stopped', flush=True)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        word, tid = proc.stdout.readline().split()  # the reader thread itself (numpy's BLAS threads block
        assert word == "reader" and int(tid) != proc.pid  # signals: one sent there would never arrive)
        assert ctypes.CDLL(None, use_errno=True).syscall(TGKILL, proc.pid, int(tid), signal.SIGINT) == 0
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "stopped" in out, err
