"""Streaming inference: frames -> backbone once per frame -> overlapping clips -> captions, as they come.

    model = load_captioner()                        # onnxruntime; load_captioner(runtime="torch") for PyTorch
    for clip in caption_stream(open_source("examples/pour.mp4"), model, tail=True):
        print(clip.start_seconds, clip.end_seconds, clip.caption.text)

Memory is bounded by the window: L feature maps (and L images only when `keep_images`), one batch of
frames in flight, whatever the length of the stream. The caller stores each clip before asking for
the next, so a clip's latency is its own, never the stream's.
"""
from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from rsk.captioner.backbone import Backbone, FeatureFrame, frame_features, load_backbone
from rsk.captioner.runtime import Caption, Captioner
from rsk.captioner.stream import Frame, clips
from rsk.errors import CheckpointError, VideoError


@dataclass(frozen=True)
class CaptionedClip:
    """One clip of a stream with its caption, on the stream's clock and (when known) the wall clock."""

    index: int  # k: 0 for the first clip of the stream
    caption: Caption
    fps: float
    start_seconds: float  # stream time of the first frame
    end_seconds: float  # stream time of the last frame
    wallclock_start: datetime | None
    wallclock_end: datetime | None
    captured: float  # time.perf_counter() when the clip's last frame was decoded or captured
    captioned: float  # time.perf_counter() when its caption was ready
    frames: tuple[FeatureFrame, ...]  # the window with features and images, only with keep_images; else ()
    new_from: int  # frames[new_from:] are the ones no earlier clip covered

    @property
    def start_frame(self) -> int:
        return self.caption.start_frame

    @property
    def end_frame(self) -> int:
        return self.caption.end_frame


def check_backbone(model: Captioner, backbone: Backbone) -> None:
    """CheckpointError when the model was trained on features of another backbone or shape."""
    want_name = model.backbone.get("name")
    want_shape = model.backbone.get("feature_shape")
    if want_name and want_name != backbone.name:
        raise CheckpointError(
            f"the checkpoint was trained on {want_name} features, not {backbone.name}; use --backbone {want_name}"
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
) -> Iterator[CaptionedClip]:
    """Caption every clip of `source` (window L = the checkpoint's clip length unless given).

    Each frame goes through the backbone exactly once, in batches of floor(L/2); the clips that
    overlap it reuse its features. Raises VideoError when the stream is shorter than one window
    and `tail` is off (nothing would be captioned).
    """
    window = window or model.clip_len
    if window < 1:
        raise ValueError(f"window must be at least 1 frame, got {window}")
    backbone = backbone or load_backbone(model.backbone.get("name") or "efficientnet-lite0")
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
    threads = model.use_threads(1) if backbone.runtime == "onnx" else contextlib.nullcontext()
    threads.__enter__()
    # A model that reads every k-th frame of a clip (frame_stride k) never sees the other frames when
    # every clip starts on a multiple of k (the clip stride floor(L/2) is one): skip them in the CNN.
    k_stride = max(1, int(getattr(model.train_config, "frame_stride", 1) or 1))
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
            yield CaptionedClip(
                index=k,
                caption=caption,
                fps=fps,
                start_seconds=first.t,
                end_seconds=last.t,
                wallclock_start=first.wallclock,
                wallclock_end=last.wallclock,
                captured=last.captured,
                captioned=time.perf_counter(),
                frames=window_frames if keep_images else (),
                new_from=new_from,
            )
            prev_end = last.index
            k += 1
    finally:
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
