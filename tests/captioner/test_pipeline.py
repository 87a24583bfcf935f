"""Streaming inference end to end on real videos with a tiny random captioner built from the model config."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from rsk.captioner.attention_video import AttentionVideo, overlay
from rsk.captioner.backbone import load_backbone
from rsk.captioner.pipeline import caption_stream
from rsk.captioner.stream import open_source
from rsk.errors import CheckpointError, VideoError

from ._media import ROOT, frame_image, tiny_model, write_video


@pytest.fixture(scope="module")
def backbone():
    return load_backbone()  # onnxruntime, exported once into the cache


@pytest.fixture(scope="module")
def model():
    return tiny_model()


def test_clips_captions_and_times(tmp_path: Path, backbone, model):
    video = write_video(tmp_path / "v.mp4", n=75, fps=25)
    before = backbone.frames_seen
    out = list(caption_stream(open_source(video), model, backbone=backbone))
    assert [(c.start_frame, c.end_frame) for c in out] == [(0, 29), (15, 44), (30, 59), (45, 74)]
    assert [c.index for c in out] == [0, 1, 2, 3]
    # each frame through the CNN once: 75 frames, not 4 clips x 30
    assert backbone.frames_seen - before == 75
    c = out[1]
    assert (c.start, c.end, c.fps) == (pytest.approx(15 / 25), pytest.approx(44 / 25), 25.0)
    assert c.maps.shape == (30, 7, 7)
    np.testing.assert_allclose(c.maps.sum(axis=(1, 2)), 1.0, atol=1e-5)
    assert all(w in model.vocab for w in c.tokens)
    assert len(c.probs) == len(c.tokens)
    assert c.captioned >= c.captured
    assert c.frames == ()  # nothing but the caption is kept unless asked


def test_numpy_blas_runs_on_one_thread_while_captioning_and_gets_its_pool_back(tmp_path: Path, backbone, model):
    """OpenBLAS's pool spins on the cores after each small matrix product and took them from onnxruntime
    (docs/benchmarks.md, "Real video"): while clips are captioned it has one thread, afterwards its own."""
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads() -> list[int]:
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    if not blas_threads():
        pytest.skip("this NumPy reports no BLAS library to threadpoolctl")
    video = write_video(tmp_path / "v.mp4", n=45)
    with threadpool_limits(limits=2, user_api="blas"):  # a pool of two, as on the 2-core machine
        seen = []
        for _clip in caption_stream(open_source(video), model, backbone=backbone,
                                    on_frame=lambda _f: seen.append(blas_threads())):
            seen.append(blas_threads())
        assert seen and all(threads == [1] * len(threads) for threads in seen)
        assert blas_threads() == [2] * len(blas_threads())
        # two streams at once (two cameras): the one that ends first leaves the other its limit, and
        # the pool gets its own setting back when the last one ends, whatever the order
        first = caption_stream(open_source(video), model, backbone=backbone)
        second = caption_stream(open_source(video), model, backbone=backbone)
        next(first), next(second)
        assert blas_threads() == [1] * len(blas_threads())
        list(first)
        assert blas_threads() == [1] * len(blas_threads())
        list(second)
        assert blas_threads() == [2] * len(blas_threads())


def test_reused_features_give_the_same_caption_as_a_fresh_clip(tmp_path: Path, backbone, model):
    video = write_video(tmp_path / "v.mp4", n=45)
    streamed = list(caption_stream(open_source(video), model, backbone=backbone))[1]  # frames 15..44
    frames = [f.image for f in open_source(video)][15:45]
    direct = model.caption(backbone(frames), 15, 44)
    assert list(streamed.tokens) == direct.tokens
    np.testing.assert_allclose(streamed.probs, direct.probs, atol=1e-5)


def test_frames_a_strided_model_never_reads_skip_the_cnn(tmp_path: Path, backbone):
    model = tiny_model(frame_stride=3)  # reads frames 0, 3, ..., 27 of each clip, as the shipped preset
    video = write_video(tmp_path / "v.mp4", n=80)
    before = backbone.frames_seen
    out = list(caption_stream(open_source(video), model, backbone=backbone, tail=True))
    assert backbone.frames_seen - before == 27  # frames 0, 3, ..., 78
    assert [(c.start_frame, c.end_frame) for c in out] == [(0, 29), (15, 44), (30, 59), (45, 74), (51, 79)]
    images = [f.image for f in open_source(video)]
    for clip in (out[1], out[-1]):
        every_frame = backbone(images[clip.start_frame : clip.end_frame + 1])  # all frames, computed
        direct = model.caption(every_frame, clip.start_frame, clip.end_frame)
        assert list(clip.tokens) == direct.tokens
        np.testing.assert_allclose(clip.probs, direct.probs, atol=1e-5)
        np.testing.assert_allclose(clip.maps, direct.attention, atol=1e-5)


def test_short_video_needs_tail(tmp_path: Path, backbone, model):
    video = write_video(tmp_path / "short.mp4", n=20)
    with pytest.raises(VideoError, match="20 frames, shorter than one window of 30.*--tail"):
        list(caption_stream(open_source(video), model, backbone=backbone))
    (only,) = caption_stream(open_source(video), model, backbone=backbone, tail=True)
    assert (only.start_frame, only.end_frame) == (0, 19)
    assert only.maps.shape == (20, 7, 7)


def test_tail_clip_after_the_last_full_one(tmp_path: Path, backbone, model):
    video = write_video(tmp_path / "v.mp4", n=50)
    ends = [c.end_frame for c in caption_stream(open_source(video), model, backbone=backbone, tail=True)]
    assert ends == [29, 44, 49]


def test_window_is_the_checkpoint_clip_length_unless_given(tmp_path: Path, backbone):
    video = write_video(tmp_path / "v.mp4", n=30)
    ends = [c.end_frame for c in caption_stream(open_source(video), tiny_model(clip_len=10), backbone=backbone)]
    assert ends == [9, 14, 19, 24, 29]
    ends = [c.end_frame for c in caption_stream(open_source(video), tiny_model(), backbone=backbone, window=20)]
    assert ends == [19, 29]


def test_a_clip_spans_the_training_clips_duration_at_any_frame_rate():
    model = tiny_model(frame_stride=3)  # 30 frames at 30 fps, every 3rd read: 10 steps 0.1 s apart
    assert [model.window_for(f) for f in (30, 29.97, 25, 24, 15, 10, 6, 60)] == [30, 30, 30, 30, 15, 10, 6, 60]
    assert model.steps_for(30, 30) == list(range(0, 30, 3))
    assert model.steps_for(10, 10) == list(range(10))  # every frame of a 10 fps clip
    assert model.steps_for(15, 15) == [0, 2, 3, 5, 6, 8, 9, 11, 12, 14]  # 1.5 j, rounded half up
    assert model.steps_for(6, 6) == [0, 1, 1, 2, 2, 3, 4, 4, 5, 5]  # repeated: the source is slower
    assert model.steps_for(60, 60) == list(range(0, 60, 6))
    assert len(model.steps_for(4, 10)) == 4  # a short tail clip reads what it holds


def two_rates(tmp_path: Path, n: int, keep: int, frames=None) -> tuple[str, str]:
    """Globs of two PNG sequences: n frames, and every `keep`-th of them (a slower camera's film of the
    same scene); lossless, so that both give the backbone the same pixels. `frames`: RGB images (the
    test pattern when None)."""
    fast, slow = tmp_path / "fast", tmp_path / "slow"
    fast.mkdir(), slow.mkdir()
    for i in range(n):
        image = cv2.cvtColor(frame_image(i) if frames is None else frames[i], cv2.COLOR_RGB2BGR)
        cv2.imwrite(str(fast / f"{i:03d}.png"), image)
        if i % keep == 0:
            cv2.imwrite(str(slow / f"{i // keep:03d}.png"), image)
    return str(fast / "*.png"), str(slow / "*.png")


def test_a_slower_camera_gives_the_captions_of_the_same_moments(tmp_path: Path, backbone):
    """Every 3rd frame of a 30 fps stream, as a 10 fps camera would see it: each clip covers the same
    second and the model reads the very frames it reads at 30 fps, so the captions are the same."""
    model = tiny_model(frame_stride=3)
    fast, slow = two_rates(tmp_path, 90, 3)
    at30 = list(caption_stream(open_source(fast, fps=30), model, backbone=backbone))
    at10 = list(caption_stream(open_source(slow, fps=10), model, backbone=backbone))
    assert [(c.start_frame, c.end_frame) for c in at10] == [(0, 9), (5, 14), (10, 19), (15, 24), (20, 29)]
    assert [(c.start, c.end) for c in at10] == [(pytest.approx(a.start), pytest.approx(a.end - 2 / 30)) for a in at30]
    for a, b in zip(at30, at10):
        assert list(a.tokens) == list(b.tokens)
        np.testing.assert_allclose(a.probs, b.probs, atol=1e-5)
    assert at10[0].maps.shape == (10, 7, 7)  # one map per frame of the clip


def test_a_faster_camera_reads_the_same_moments_and_skips_the_frames_it_never_reads(tmp_path: Path, backbone):
    """A 60 fps stream against every 2nd frame of it as 30 fps: clips of 60 frames read every 6th (the
    frames the 30 fps clips read), the same captions, and the backbone runs on those frames only."""
    model = tiny_model(frame_stride=3)
    fast, slow = two_rates(tmp_path, 180, 2)
    at30 = list(caption_stream(open_source(slow, fps=30), model, backbone=backbone))
    before = backbone.frames_seen
    at60 = list(caption_stream(open_source(fast, fps=60), model, backbone=backbone))
    assert backbone.frames_seen - before == 30  # every 6th of 180 frames
    assert [(c.start_frame, c.end_frame) for c in at60] == [(0, 59), (30, 89), (60, 119), (90, 149), (120, 179)]
    assert len(at30) == len(at60)
    for a, b in zip(at30, at60):
        assert list(a.tokens) == list(b.tokens)
        np.testing.assert_allclose(a.probs, b.probs, atol=1e-5)


def test_the_shipped_model_sees_a_60_fps_copy_as_familiar_as_the_original(tmp_path: Path):
    """The familiarity gauge reads the frames the model reads: at 60 fps (every frame of examples/pour.mp4
    twice) the same familiarity, calibrated confidence and caption as at 30 fps, clip by clip (it once
    read every 3rd frame of the window, half of them never computed)."""
    from rsk.captioner.runtime import load_captioner

    model = load_captioner(None)
    frames = [f.image for _, f in zip(range(75), open_source(ROOT / "examples" / "pour.mp4"))]
    fast, slow = two_rates(tmp_path, 150, 2, frames=[frames[i // 2] for i in range(150)])
    at30 = list(caption_stream(open_source(slow, fps=30), model))
    at60 = list(caption_stream(open_source(fast, fps=60), model))
    assert len(at30) == len(at60) == 4
    for a, b in zip(at30, at60):
        assert a.familiarity is not None and b.familiarity == pytest.approx(a.familiarity, abs=1e-6)
        assert b.sentence_confidence == pytest.approx(a.sentence_confidence, abs=1e-6)
        assert list(a.tokens) == list(b.tokens)


def test_a_familiar_clip_says_what_its_agent_reaches_for():
    """The shipped model on examples/pour.mp4 (familiar throughout) anticipates on every clip, and names the
    glass_cup while the hand still reaches (tests/cli/test_real_video.py: an unfamiliar clip is not asked)."""
    from rsk.captioner.pipeline import ANTICIPATED, UNFAMILIAR
    from rsk.captioner.runtime import load_captioner

    clips = list(caption_stream(open_source(ROOT / "examples" / "pour.mp4"), load_captioner(None)))
    assert all(c.familiarity >= UNFAMILIAR and [a for a, _, _ in c.anticipation] == list(ANTICIPATED) for c in clips)
    assert clips[1].text == "human empty_move" and clips[1].anticipation[0][:2] == ("grasp", "glass_cup")


@pytest.mark.parametrize("level", [0, 128, 255])
def test_a_blank_feed_is_unfamiliar_and_its_words_worth_nothing(tmp_path: Path, level):
    """A covered lens or a dead feed (a frame of one grey level) has a whitened energy inside the training
    clips' range, and the shipped model once called it `human empty_move` at a calibrated 0.41, reaching for
    a cereal_box. Now such a clip is unfamiliar, confidence 0, with no anticipation and nothing measured;
    a dim but real scene (examples/pour.mp4 at a tenth of its brightness) is not blank."""
    from rsk.captioner.backbone import frame_contrast
    from rsk.captioner.pipeline import BLANK_CONTRAST
    from rsk.captioner.runtime import load_captioner

    model = load_captioner(None)
    blank = tmp_path / "blank.mp4"
    writer = cv2.VideoWriter(str(blank), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (160, 120))
    for _ in range(45):
        writer.write(np.full((120, 160, 3), level, np.uint8))
    writer.release()
    clips = list(caption_stream(open_source(blank), model))
    assert clips and all(c.familiarity == 0.0 and c.confidence == 0.0 and c.anticipation == () for c in clips)
    frames = [f.image for _, f in zip(range(60), open_source(ROOT / "examples" / "pour.mp4"))]
    dim = [(im // 10).astype(np.uint8) for im in frames]
    assert min(frame_contrast(im) for im in dim) > BLANK_CONTRAST
    dim_clips = list(caption_stream(iter_frames(dim), model))
    assert all(c.confidence > 0 for c in dim_clips)


def test_a_feed_of_noise_is_unfamiliar_and_its_words_worth_nothing(tmp_path: Path):
    """Snow (a receiver without signal, a broken sensor, random bytes): its whitened energy lies inside the
    training clips' range, and the shipped model called it `human empty_move` with a calibrated confidence.
    Its neighbouring pixels do not correlate, so it is no picture: familiarity 0, confidence 0. The same
    scene under heavy sensor noise (examples/pour.mp4 plus Gaussian noise of 40 grey levels) is a picture."""
    from rsk.captioner.backbone import frame_structure
    from rsk.captioner.pipeline import NOISE_STRUCTURE
    from rsk.captioner.runtime import load_captioner

    model = load_captioner(None)
    rng = np.random.default_rng(0)
    snow = [rng.integers(0, 256, (120, 160, 3), dtype=np.uint8) for _ in range(45)]
    assert max(frame_structure(im) for im in snow) < NOISE_STRUCTURE
    clips = list(caption_stream(iter_frames(snow), model))
    assert clips and all(c.familiarity == 0.0 and c.confidence == 0.0 and c.anticipation == () for c in clips)
    frames = [f.image for _, f in zip(range(60), open_source(ROOT / "examples" / "pour.mp4"))]
    noisy = [np.clip(im + rng.normal(0, 40, im.shape), 0, 255).astype(np.uint8) for im in frames]
    assert min(frame_structure(im) for im in noisy) > NOISE_STRUCTURE
    assert min(frame_structure(im) for im in frames) > 0.8
    assert all(c.confidence > 0 for c in caption_stream(iter_frames(noisy), model))


@pytest.mark.parametrize("shape", [(1, 9), (9, 1), (3, 3, 3), (2, 400, 3), (480, 640, 4)])
def test_frame_structure_of_odd_frames(shape):
    """A frame of one row, one column, a few pixels or four channels gets a number in [-1, 1]; one value
    throughout counts as structured (frame_contrast finds it blank)."""
    from rsk.captioner.backbone import frame_structure

    rng = np.random.default_rng(1)
    assert frame_structure(np.zeros(shape, np.uint8)) == 1.0
    assert -1.0 <= frame_structure(rng.integers(0, 256, shape, dtype=np.uint8)) <= 1.0


def test_no_picture_reads_the_measured_frames():
    """A clip shows no picture when every computed frame is blank, or every frame whose structure was
    measured (the last of each backbone batch) is blank or noise; one measured picture is a picture, and
    frames no clip reads do not count."""
    from rsk.captioner.backbone import FeatureFrame
    from rsk.captioner.pipeline import no_picture

    feat = np.zeros((1, 1, 1), np.float32)

    def frame(contrast, structure=None, computed=True):
        return FeatureFrame(0, 0.0, None, 0.0, feat if computed else None, None, contrast, structure)

    black, snow, scene = frame(0.5), frame(70.0), frame(40.0)
    assert no_picture([black, black, frame(0.5, 1.0)])
    assert no_picture([snow, snow, frame(70.0, 0.01), snow, frame(70.0, 0.02)])
    assert no_picture([black, frame(0.5, 1.0), snow, frame(70.0, 0.0)])
    assert not no_picture([snow, frame(70.0, 0.01), scene, frame(40.0, 0.9)])
    assert not no_picture([scene, scene, frame(40.0, 0.9)])
    assert not no_picture([scene, scene])  # nothing measured, not blank: a picture
    assert no_picture([frame(40.0, computed=False), black, black])


def iter_frames(images):
    from rsk.captioner.frames import Frame

    return [Frame(i, image, i / 30.0) for i, image in enumerate(images)]


def test_checkpoint_of_another_backbone(tmp_path: Path, backbone):
    video = write_video(tmp_path / "v.mp4", n=30)
    with pytest.raises(CheckpointError, match="trained on resnet50 features") as err:
        list(caption_stream(open_source(video), tiny_model(backbone="resnet50"), backbone=backbone))
    # the advice names only options `rsk caption` has (it once advised a --backbone no command took)
    import re

    import typer.main

    from rsk.cli.main import app

    caption_opts = {o for p in typer.main.get_command(app).commands["caption"].params for o in p.opts}
    advised = set(re.findall(r"--[a-z][a-z-]+", str(err.value)))
    assert advised and advised <= caption_opts, advised


def test_attention_video_writes_each_frame_once(tmp_path: Path, backbone, model):
    video = write_video(tmp_path / "v.mp4", n=50)
    out = tmp_path / "att.mp4"
    source = open_source(video)
    with AttentionVideo(out, fps=source.fps) as writer:
        for clip in caption_stream(source, model, backbone=backbone, tail=True, keep_images=True):
            assert len(clip.frames) == 30 and clip.frames[0].image is not None
            writer.write(clip)
    assert writer.frames_written == 50
    assert out.exists() and not list(tmp_path.glob(".att*"))
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 50
    ok, first = cap.read()
    assert ok and first.shape == (48, 64, 3)


def test_overlay_marks_the_attention_peak():
    image = np.full((70, 70, 3), 128, np.uint8)
    att = np.zeros((7, 7), np.float32)
    att[1, 5] = 1.0
    bgr = overlay(image, att, "wam grasp glass_cup")
    # JET maps the peak to red: the peak's cell is redder than the opposite corner
    assert bgr[15, 55, 2] > bgr[15, 55, 0] and bgr[15, 55, 2] > bgr[5, 5, 2] - 1
    assert not np.array_equal(bgr[5, 5], bgr[15, 55])


def test_model_without_attention_streams_too(tmp_path: Path, backbone):
    video = write_video(tmp_path / "v.mp4", n=30)
    (clip,) = caption_stream(open_source(video), tiny_model(attention=False), backbone=backbone)
    assert clip.maps is None


def test_frame_images_are_resized_from_any_size(backbone):
    feats = backbone([frame_image(0, (640, 480)), frame_image(0, (1280, 720))])
    assert feats.shape == (2, 1280, 7, 7)


def test_inference_settings_come_from_the_checkpoint_and_the_caller():
    from rsk.captioner.config import InferenceConfig
    from rsk.errors import UsageError

    model = tiny_model(clip_len=10, backbone="efficientnet-lite0-s16")
    assert model.inference() == InferenceConfig(window=10, backbone="efficientnet-lite0-s16")
    assert model.inference(window=20, tail=True, beam_size=None).window == 20  # None keeps the default
    with pytest.raises(UsageError, match="--window 0"):
        model.inference(window=0)


def test_inference_settings_are_not_training_settings():
    """How a model is run (per run, InferenceConfig) is no part of how it was trained (saved in the
    checkpoint, TrainConfig): the clip length and the backbone it was trained on only give defaults."""
    from dataclasses import fields

    from rsk.captioner.config import InferenceConfig, TrainConfig

    per_run = {f.name for f in fields(InferenceConfig)} - {"window", "backbone"}
    assert per_run == {"tail", "runtime", "backbone_weights", "beam_size", "batch"}
    assert not per_run & {f.name for f in fields(TrainConfig)}
    assert "window" not in {f.name for f in fields(TrainConfig)}  # TrainConfig says clip_len: what it saw


def test_caption_source_opens_the_source_before_the_checkpoint(tmp_path: Path):
    from rsk.captioner.pipeline import caption_source

    with pytest.raises(VideoError, match="no such file"):  # a bad source fails first, whatever the checkpoint
        caption_source(str(tmp_path / "nope.mp4"), tmp_path / "no-checkpoint.pt")
    with pytest.raises(CheckpointError, match="checkpoint not found"):
        caption_source(str(write_video(tmp_path / "v.mp4", n=30)), tmp_path / "no-checkpoint.pt")
