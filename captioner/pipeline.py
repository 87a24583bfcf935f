"""Streaming inference: frames -> backbone once per frame -> overlapping clips -> clip observations.

    model = load_checkpoint()
    for clip in caption_stream(open_source("examples/pour.mp4"), model, tail=True):
        print(clip.start, clip.end, clip.text)        # an rsk.clip.ClipObservation

    stream = caption_source("examples/pour.mp4")      # source, checkpoint and backbone loaded
    # ... handed to rsk.kb.graph.recorder.record_run, which stores each clip as it comes

Memory is bounded by the window: L feature maps (and L images only when `keep_images`), one batch of
frames in flight, whatever the length of the stream. The caller stores each clip before asking for
the next, so a clip's latency is its own, never the stream's.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch

from rsk.captioner.attention_video import AttentionVideo
from rsk.captioner.backbone import Backbone, FeatureFrame, frame_features, load_backbone
from rsk.captioner.config import InferenceConfig
from rsk.captioner.model import CaptionModel
from rsk.captioner.stream import Frame, clips
from rsk.clip import ClipObservation
from rsk.errors import CheckpointError, UsageError, VideoError


def check_backbone(model: CaptionModel, backbone: Backbone) -> None:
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
    model: CaptionModel,
    backbone: Backbone | None = None,
    window: int | None = None,
    tail: bool = False,
    batch: int | None = None,
    keep_images: bool = False,
    beam_size: int = 1,
    on_frame: Callable[[FeatureFrame], None] | None = None,
) -> Iterator[ClipObservation]:
    """Caption every clip of `source` (window L = the checkpoint's clip length unless given).

    Each frame goes through the backbone exactly once, in batches of floor(L/2); the clips that
    overlap it reuse its features. Raises VideoError when the stream is shorter than one window
    and `tail` is off (nothing would be captioned).
    """
    settings = model.inference(window=window)
    window = settings.window
    backbone = backbone or load_backbone(settings.backbone, runtime=settings.runtime)
    check_backbone(model, backbone)
    fps = float(getattr(source, "fps", 30.0) or 30.0)
    name = getattr(source, "name", "stream")
    seen = 0

    def counted(items: Iterator[FeatureFrame]) -> Iterator[FeatureFrame]:
        nonlocal seen
        for item in items:
            seen += 1
            if on_frame is not None:
                on_frame(item)
            yield item

    # The backbone owns the cores (onnxruntime's threads); the small recurrent model runs on one thread.
    # Under contention torch's own thread pool made an LSTM step of hidden 16 cost 5 ms instead of 0.1.
    threads = torch.get_num_threads()
    if backbone.runtime == "onnx":
        torch.set_num_threads(1)
    # A model that reads every k-th frame of a clip (frame_stride k) never sees the other frames when
    # every clip starts on a multiple of k (the clip stride floor(L/2) is one): skip them in the CNN.
    k_stride = model.frame_stride
    every = k_stride if (window // 2) % k_stride == 0 and window // 2 > 0 else 1
    features = counted(frame_features(source, backbone, batch=batch or max(1, window // 2),
                                      keep_images=keep_images, every=every))
    zeros = np.zeros(backbone.feature_shape, np.float32)  # stands for frames the model does not read
    prev_end = None
    k = 0
    try:
        for clip in clips(features, L=window, tail=tail):
            window_frames = clip.frames
            while window_frames[0].features is None:  # a tail clip starts on the next computed frame
                window_frames = window_frames[1:]
            # (L, C, H, W); the model subsamples every k-th frame from the first, all of them computed
            stack = np.stack([zeros if f.features is None else f.features for f in window_frames])
            first, last = window_frames[0], window_frames[-1]
            caption = model.caption(stack, first.index, last.index, beam_size=beam_size)
            new_from = 0 if prev_end is None else sum(1 for f in window_frames if f.index <= prev_end)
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
            )
            prev_end = last.index
            k += 1
    finally:
        torch.set_num_threads(threads)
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


class CaptionedStream:
    """A source being captioned, clip by clip: an `rsk.clip.ClipStream` for the recorder.

    Made by `caption_source`, which loads the source, the checkpoint and the backbone first, so a
    bad input fails before anything is written. Iterating runs the model; with an attention video,
    each clip's frames are drawn into it and the clip's `attention` names its stretch of it
    (`att.mp4#t=1.500,2.467`). `progress`: a text stream for a progress bar (frames/s, the latest
    caption), or None.
    """

    def __init__(self, source: Any, model: CaptionModel, backbone: Backbone, settings: InferenceConfig, *,
                 spec: str, attention_video: Path | None = None, progress: IO[str] | None = None):
        self.spec = spec
        self.source = str(spec)
        self.fps = float(getattr(source, "fps", 30.0) or 30.0)
        self.model = model.iri
        self.frames = 0
        self._src, self._net, self._backbone, self.settings = source, model, backbone, settings
        self._video_path = attention_video
        self._progress = progress

    @property
    def dropped(self) -> int:
        return int(getattr(self._src, "dropped", 0))

    def __iter__(self) -> Iterator[ClipObservation]:
        from tqdm import tqdm

        video = AttentionVideo(self._video_path, self.fps) if self._video_path is not None else None
        bar = tqdm(total=getattr(self._src, "frame_count", None), unit="frame", desc="caption",
                   file=self._progress, disable=self._progress is None, mininterval=0.5, leave=False)

        def seen(_frame) -> None:
            self.frames += 1
            bar.update(1)

        s = self.settings
        try:
            for clip in caption_stream(self._src, self._net, backbone=self._backbone, window=s.window, tail=s.tail,
                                       batch=s.batch or None, keep_images=video is not None,
                                       beam_size=s.beam_size, on_frame=seen):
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
) -> CaptionedStream:
    """Open SOURCE (a video, camera index, frame folder, image glob or bag) for captioning with a
    checkpoint (the shipped one if None): the source first, so a bad one fails before torch work,
    then the model and its backbone. The inference settings are the checkpoint's (its window and
    backbone) unless given."""
    from rsk.captioner.model import load_checkpoint
    from rsk.captioner.stream import open_source

    if window is not None and window < 1:  # before a camera is opened
        raise UsageError(f"--window {window}: must be at least 1 frame")
    src = open_source(source, realtime=realtime, topic=topic)
    try:
        model = load_checkpoint(checkpoint)
        settings = model.inference(window=window, tail=tail, runtime=runtime, beam_size=beam_size,
                                   backbone_weights=str(backbone_weights) if backbone_weights else None)
        backbone = load_backbone(settings.backbone, runtime=settings.runtime, weights=settings.backbone_weights)
        check_backbone(model, backbone)
    except BaseException:  # release a camera or file opened above
        getattr(src, "close", lambda: None)()
        raise
    return CaptionedStream(src, model, backbone, settings, spec=source, attention_video=attention_video,
                           progress=progress)
