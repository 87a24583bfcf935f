"""Streaming inference: frames -> backbone once per frame -> overlapping clips -> clip observations.

    model = load_captioner()                          # onnxruntime; load_captioner(runtime="torch") for PyTorch
    for clip in caption_stream(open_source("examples/pour.mp4"), model, tail=True):
        print(clip.start, clip.end, clip.text)        # an rsk.clip.ClipObservation

    stream = caption_source("examples/pour.mp4")      # source, checkpoint and backbone loaded
    # ... handed to rsk.kb.graph.recorder.record_run, which stores each clip as it comes

Memory is bounded by the window: L feature maps (and L images only when `keep_images`), one batch of
frames in flight, whatever the length of the stream. The caller stores each clip before asking for
the next, so a clip's latency is its own, never the stream's.
"""
from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any, Sequence

import numpy as np

from rsk.captioner.attention_video import AttentionVideo
from rsk.captioner.backbone import Backbone, FeatureFrame, frame_features, load_backbone
from rsk.captioner.config import InferenceConfig
from rsk.captioner.calibration import sentence_probability
from rsk.captioner.familiarity import familiarity_gauge
from rsk.captioner.runtime import Captioner
from rsk.captioner.stream import Frame, clips
from rsk.clip import MAX_FPS, ClipObservation
from rsk.errors import CheckpointError, UsageError, VideoError
from rsk.outputs import check_writable

# A clip is measured by perception (and may be named by it) when its familiarity is below this: its
# whitened energy about 0.4 of the median-to-p99 spread past the 99th percentile of the checkpoint's
# validation clips. Chosen on synthetic renders only, by a rule fixed beforehand: the familiarity that
# 1 % of a development render's clips fall below (`rsk synth --seed 1`, 8 videos of `stream` and 8 of
# `complex`, 489 clips: 0.398), rounded down to one significant digit. At the 99th percentile itself
# (0.5), 26 of those 489 familiar renders and 127 of the 317 `complex` evaluation clips went to
# perception, which named 64 of them wrongly; real footage scores 0.01 or less (docs/captioning.md).
UNFAMILIAR = 0.3
# The actions whose object the decoder is asked for on every clip ("<agent> grasp ...?"): what the agent
# is about to take or point at, while it still reaches (rsk.kb.episodes uses it for the expected next step).
ANTICIPATED = ("grasp", "point")
# A frame whose pixel values spread by less than this (standard deviation, of 255) shows nothing but sensor
# noise: a covered lens, a dead or black feed. A clip of such frames only is unlike anything the model saw
# (familiarity 0) and its words are worth nothing (confidence 0), whatever its whitened energy says: a
# black frame's energy lies inside the training clips' range.
BLANK_CONTRAST = 2.0
# A frame whose neighbouring pixels correlate by less than this (backbone.frame_structure) is mostly noise. A
# picture of anything correlates by 0.75 or more (the least of any frame here: rendered 0.75, real 0.83), and
# under independent noise by that times the scene's share of the variance: below 0.25, noise carries more
# than two thirds of it. White noise correlates by about 0. A clip of such frames (snow, a broken sensor,
# random bytes) is treated as a blank one: its whitened energy (1.02-1.06) lies inside the training clips'
# range, and the shipped model called it `human empty_move` with a calibrated confidence.
NOISE_STRUCTURE = 0.25


def no_picture(frames) -> bool:
    """Whether a clip's computed frames show no scene: every one blank (its pixel values spread by less
    than BLANK_CONTRAST), or every one whose structure was measured (the last frame of each backbone batch,
    so every clip's last and middle frames) blank or noise (neighbouring pixels correlating by less than
    NOISE_STRUCTURE): snow or a broken sensor looks the same from frame to frame."""
    computed = [f for f in frames if f.features is not None]

    def blank(f) -> bool:
        return f.contrast is not None and f.contrast < BLANK_CONTRAST

    if computed and all(blank(f) for f in computed):
        return True
    measured = [f for f in computed if f.structure is not None]
    return bool(measured) and all(blank(f) or f.structure < NOISE_STRUCTURE for f in measured)


def check_backbone(model: Captioner, backbone: Backbone) -> None:
    """CheckpointError when the model was trained on features of another backbone or shape."""
    want_name = model.backbone.get("name")
    want_shape = model.backbone.get("feature_shape")
    if want_name and want_name != backbone.name:
        raise CheckpointError(
            f"the checkpoint was trained on {want_name} features, not {backbone.name}; caption with a "
            f"{want_name} backbone (`rsk caption` loads the checkpoint's own"
            + (", given its weights with --backbone-weights)" if want_name == "resnet50" else ")")
        )
    if want_shape and tuple(want_shape) != tuple(backbone.feature_shape):
        raise CheckpointError(
            f"the checkpoint expects features {tuple(want_shape)}, the backbone gives {backbone.feature_shape}"
        )


def caption_stream(
    source: Iterable[Frame],
    model: Captioner,
    backbone: Backbone | None = None,
    window: int | None = None,
    tail: bool = False,
    batch: int | None = None,
    keep_images: bool = False,
    beam_size: int = 1,
    on_frame: Callable[[FeatureFrame], None] | None = None,
    watcher: Any = None,
) -> Iterator[ClipObservation]:
    """Caption every clip of `source` (window L = the checkpoint's clip length unless given).

    Each frame goes through the backbone exactly once, in batches of floor(L/2); the clips that
    overlap it reuse its features. Raises VideoError when the stream is shorter than one window
    and `tail` is off (nothing would be captioned). Each clip says how familiar it looks to the
    model (`familiarity`, when the checkpoint knows its training frames); a `watcher`
    (perception.scene.SceneWatcher, one per stream) measures the frames of every clip that looks
    unfamiliar, and its Scene comes with the clip (`scene`) for the ontology to name (a checkpoint
    that cannot tell keeps its own words for every clip).
    """
    settings = model.inference(window=window)
    fps = float(getattr(source, "fps", 30.0) or 30.0)
    window = window or model.window_for(fps)  # the training clip's duration, in this source's frames
    resampled = not model.at_train_rate(fps)
    backbone = backbone or load_backbone(settings.backbone, runtime=settings.runtime)
    check_backbone(model, backbone)
    name = getattr(source, "name", "stream")
    seen = 0

    def counted(items: Iterator[FeatureFrame]) -> Iterator[FeatureFrame]:
        nonlocal seen
        for item in items:
            seen += 1
            if on_frame is not None:
                on_frame(item)
            yield item

    # A model that reads every k-th frame of a clip (frame_stride k) never sees the other frames when
    # every clip starts on a multiple of k (the clip stride floor(L/2) is one): skip them in the CNN.
    k_stride = model.frame_stride
    # At another frame rate the model reads frames `spacing` apart: a whole spacing skips the same way.
    spacing = k_stride * fps / model.train_fps if resampled else k_stride
    skip = int(round(spacing)) if abs(spacing - round(spacing)) < 1e-6 else 1
    every = skip if skip >= 1 and window // 2 > 0 and (window // 2) % skip == 0 else 1
    features = counted(frame_features(source, backbone, batch=batch or max(1, window // 2),
                                      keep_images=keep_images or watcher is not None, every=every))
    gauge = familiarity_gauge(model)
    calibration = (model.info or {}).get("calibration")
    zeros = np.zeros(backbone.feature_shape, np.float32)  # stands for frames the model does not read
    prev_end = None
    k = 0
    # The backbone owns the cores (onnxruntime's threads); the small recurrent model runs on one thread,
    # and so does NumPy's BLAS (numpy_blas_on_one_thread).
    threads = model.use_threads(1) if backbone.runtime == "onnx" else contextlib.nullcontext()
    threads.__enter__()
    blas = numpy_blas_on_one_thread()
    blas.__enter__()
    try:
        for clip in clips(features, L=window, tail=tail):
            window_frames = clip.frames
            while window_frames[0].features is None:  # a tail clip starts on the next computed frame
                window_frames = window_frames[1:]
            # (L, C, H, W); the model subsamples every k-th frame from the first, all of them computed
            stack = np.stack([zeros if f.features is None else f.features for f in window_frames])
            first, last = window_frames[0], window_frames[-1]
            # another frame rate: the model reads the frames nearest to its training spacing
            steps = model.steps_for(len(window_frames), fps) if resampled else None
            energy, familiar = (None, None) if gauge is None else \
                gauge(stack[steps], sampled=True) if resampled else gauge(stack)  # the frames the model reads
            blank = no_picture(window_frames)  # no scene to caption
            if blank:
                familiar = 0.0
            unfamiliar = familiar is not None and familiar < UNFAMILIAR
            # what the agent reaches for, in the model's words: asked only where its words are worth anything
            asked = () if unfamiliar else ANTICIPATED
            if resampled:
                caption = model.caption_batch(stack[steps][None], [(first.index, last.index)], beam_size,
                                              steps=steps, anticipate=asked)[0]
            else:
                caption = model.caption(stack, first.index, last.index, beam_size=beam_size, anticipate=asked)
            new_from = 0 if prev_end is None else sum(1 for f in window_frames if f.index <= prev_end)
            sentence = 0.0 if blank else None
            if calibration is not None and not blank:  # P(the sentence is right | its words, the clip's energy)
                sentence = sentence_probability(caption.probs, calibration, energy)
            scene = None
            if watcher is not None and unfamiliar and not blank:  # a blank clip holds nothing to measure
                scene = watcher.observe([f.image for f in window_frames], new_from)
            anticipation = tuple((action, word, float(p)) for action, (word, p) in (caption.anticipation or {}).items())
            yield ClipObservation(
                index=k,
                start_frame=caption.start_frame,
                end_frame=caption.end_frame,
                start=first.t,  # the frames' own times: bag stamps, camera time, index / fps of a file
                end=last.t,
                fps=fps,
                tokens=tuple(caption.tokens),
                probs=tuple(float(p) for p in caption.probs),
                wallclock_start=first.wallclock,
                wallclock_end=last.wallclock,
                captured=last.captured,
                captioned=time.perf_counter(),
                maps=caption.attention,
                frames=window_frames if keep_images else (),
                new_from=new_from,
                familiarity=familiar,
                sentence_confidence=sentence,
                scene=scene,
                anticipation=anticipation,
                picture=not blank,
            )
            prev_end = last.index
            k += 1
    finally:
        blas.__exit__(None, None, None)
        threads.__exit__(None, None, None)
        close = getattr(source, "close", None)
        if close is not None:
            close()
    if k == 0:
        if seen == 0:
            raise VideoError(f"{name}: no frames to caption (zero-length video or empty stream)")
        raise VideoError(
            f"{name}: {seen} frames, shorter than one window of {window}; "
            "caption it as one short clip with --tail, or lower --window"
        )


_blas_lock = threading.Lock()
_blas_streams = 0     # streams being captioned now, in any thread
_blas_limits: Any = None  # the limit they share, set by the first and lifted by the last


@contextlib.contextmanager
def numpy_blas_on_one_thread() -> Iterator[None]:
    """NumPy's BLAS (OpenBLAS in its wheels) on one thread while the context holds.

    rsk's own matrix products per clip are small (the familiarity whitening, the calibration, the step
    filter), but each wakes OpenBLAS's pool, whose threads then spin on the cores for a while after the
    call, exactly when onnxruntime and LiteRT want both of them for the backbone and perception. On a
    real 640x480 clip measured by perception, one thread here cut the whole `rsk caption` from 8.3 to
    6.3 s of CPU, every triple the same (docs/benchmarks.md, "Real video"). The limit is global to the
    process (threadpoolctl): streams captioned at once share it, the first sets it and the last gives the
    pool its own setting back, whatever order they end in.
    """
    global _blas_streams, _blas_limits
    with _blas_lock:
        if _blas_streams == 0:
            from threadpoolctl import threadpool_limits

            _blas_limits = threadpool_limits(limits=1, user_api="blas")
        _blas_streams += 1
    try:
        yield
    finally:
        with _blas_lock:
            _blas_streams -= 1
            if _blas_streams == 0:
                _blas_limits.restore_original_limits()
                _blas_limits = None


class CaptionedStream:
    """A source being captioned, clip by clip: an `rsk.clip.ClipStream` for the recorder.

    Made by `caption_source`, which loads the source, the checkpoint and the backbone first, so a
    bad input fails before anything is written. Iterating runs the model; with an attention video,
    each clip's frames are drawn into it and the clip's `attention` names its stretch of it
    (`att.mp4#t=1.500,2.467`). `progress`: a text stream for a progress bar (frames/s, the latest
    caption), or None.
    """

    def __init__(self, source: Any, model: Captioner, backbone: Backbone, settings: InferenceConfig, *,
                 spec: str, attention_video: Path | None = None, progress: IO[str] | None = None,
                 watcher: Any = None):
        self.spec = spec
        self.source = str(spec)
        self.fps = float(getattr(source, "fps", 30.0) or 30.0)
        self.model = model.iri
        self.frames = 0
        self._src, self._net, self._backbone, self.settings = source, model, backbone, settings
        self._video_path = attention_video
        self._progress = progress
        self._watcher = watcher

    @property
    def dropped(self) -> int:
        return int(getattr(self._src, "dropped", 0))

    def __iter__(self) -> Iterator[ClipObservation]:
        video = AttentionVideo(self._video_path, self.fps) if self._video_path is not None else None
        if self._progress is None:  # no bar: tqdm is not even imported
            bar: Any = _NoBar()
        else:
            from tqdm import tqdm

            bar = tqdm(total=getattr(self._src, "frame_count", None), unit="frame", desc="caption",
                       file=self._progress, mininterval=0.5, leave=False)

        def seen(_frame) -> None:
            self.frames += 1
            bar.update(1)

        s = self.settings
        try:
            for clip in caption_stream(self._src, self._net, backbone=self._backbone, window=s.window, tail=s.tail,
                                       batch=s.batch or None, keep_images=video is not None,
                                       beam_size=s.beam_size, on_frame=seen, watcher=self._watcher):
                if video is not None:
                    video.write(clip)
                    clip = dataclasses.replace(clip, attention=f"{video.path}#t={clip.start:.3f},{clip.end:.3f}",
                                               frames=())
                bar.set_postfix_str(f"clip {clip.index}: {clip.text[:40]}", refresh=False)
                yield clip
        finally:
            bar.close()
            if video is not None:
                video.close()

    def close(self) -> None:
        getattr(self._src, "close", lambda: None)()


class _NoBar:
    def update(self, n: int = 1) -> None: ...

    def set_postfix_str(self, text: str, refresh: bool = True) -> None: ...

    def close(self) -> None: ...


class DeferredWatcher:
    """A scene watcher made when the first clip needs measuring (`make()` -> a SceneWatcher), so a run
    whose clips all look familiar imports no perception and loads none of its networks."""

    def __init__(self, make: Callable[[], Any]):
        self._make = make
        self.watcher: Any = None

    def observe(self, images: Sequence[np.ndarray], new_from: int = 0) -> Any:
        if self.watcher is None:
            self.watcher = self._make()
        return self.watcher.observe(images, new_from)


MAX_WINDOW = 3600  # frames in one clip; a larger window is a typo (and allocates its features)


def caption_source(
    source: str,
    checkpoint: str | Path | None = None,
    *,
    window: int | None = None,
    tail: bool | None = None,
    runtime: str | None = None,
    backbone_weights: str | Path | None = None,
    beam_size: int | None = None,
    realtime: bool = False,
    topic: str | None = None,
    attention_video: Path | None = None,
    progress: IO[str] | None = None,
    perception: Sequence[str] | Callable[[], Sequence[str]] | None = None,
    fps: float | None = None,
) -> CaptionedStream:
    """Open SOURCE (a video, camera index, frame folder, image glob or bag) for captioning with a
    checkpoint (the shipped one if None; a .pt or its .onnx.zip): the source first, so a bad one
    fails before the model loads, then the model and its backbone. The inference settings are the
    checkpoint's (its window, as long in time as its training clips at the source's frame rate, and its
    backbone) unless given; `runtime` ("onnx", the default, or "torch")
    runs both the captioner and the backbone. `perception`: the WordNet synsets of the objects to look
    for in clips the model does not find familiar (real camera footage; see perception/scene.py), or a
    function giving them, or None for none. The watcher is made, and perception imported, at the first
    unfamiliar clip: a run the model finds familiar throughout never loads it. `fps`: the source's rate
    where it carries none or a wrong one (image folders: 30 assumed); a bag's frames keep their stamps."""
    from rsk.captioner.runtime import load_captioner
    from rsk.captioner.stream import open_source

    if window is not None and not 1 <= window <= MAX_WINDOW:  # before a camera is opened
        raise UsageError(f"--window {window}: must be 1-{MAX_WINDOW} frames (a clip of 2 minutes at 30 fps at most)")
    if fps is not None and not 0 < fps <= MAX_FPS:
        raise UsageError(f"--fps {fps:g}: must be above 0 and at most {MAX_FPS} frames per second")
    check_writable(attention_video, "--attention-video")  # before anything is captioned
    src = open_source(source, fps=fps, realtime=realtime, topic=topic)
    try:
        model = load_captioner(checkpoint, runtime=runtime or "onnx")
        fps = float(getattr(src, "fps", 30.0) or 30.0)
        settings = model.inference(window=window or model.window_for(fps), tail=tail, runtime=runtime,
                                   beam_size=beam_size,
                                   backbone_weights=str(backbone_weights) if backbone_weights else None)
        backbone = load_backbone(settings.backbone, runtime=settings.runtime, weights=settings.backbone_weights)
        check_backbone(model, backbone)
    except BaseException:  # release a camera or file opened above
        getattr(src, "close", lambda: None)()
        raise
    watcher = None
    if perception is not None:
        fps = float(getattr(src, "fps", 30.0) or 30.0)

        def make_watcher():
            from rsk.captioner.perception.hands import load_hand_finder
            from rsk.captioner.perception.scene import SceneWatcher

            synsets = perception() if callable(perception) else perception
            return SceneWatcher(synsets=list(synsets), make_hands=load_hand_finder, fps=fps)

        watcher = DeferredWatcher(make_watcher)
    return CaptionedStream(src, model, backbone, settings, spec=source, attention_video=attention_video,
                           progress=progress, watcher=watcher)
