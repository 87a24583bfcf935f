"""What a captioner is and says, whatever runs it: `Caption`, the `Captioner` interface both runtimes
implement (PyTorch's `CaptionModel` in rsk.captioner.model, `OnnxCaptioner` in rsk.captioner.runtime),
the shipped checkpoint, and the names of a checkpoint's ONNX form. Needs neither torch nor onnxruntime.

    caption = model.caption(features, start_frame=15, end_frame=44)    # any Captioner
    caption.text, caption.confidence, caption.attention.shape
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from importlib.resources import as_file, files
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rsk.captioner.config import InferenceConfig, ModelConfig, TrainConfig
from rsk.captioner.vocab import EOS_ID, SPECIALS, Vocabulary
from rsk.errors import CheckpointError

SHIPPED = "rsk-seq2seq-concat-att.pt"  # the shipped checkpoint, in captioner/checkpoints/
TRAIN_FPS = 30.0  # the frame rate of rsk's renders and of RS-RGBD, which every checkpoint so far was trained on
# the ONNX form of a checkpoint (rsk.captioner.runtime reads it, rsk.captioner.export writes it)
EXPORT_KIND = "rsk.captioner.seq2seq.onnx"
EXPORT_FORMAT = 1
EXPORT_SUFFIX = ".onnx.zip"
ONNX_OPSET = 17


@dataclass
class Caption:
    """One clip's caption: words, each word's probability, attention per frame and the frame range."""

    tokens: list[str]
    probs: list[float]
    attention: np.ndarray | None  # (T, H, W), each map sums to 1; None for models without attention
    start_frame: int
    end_frame: int  # inclusive
    # What the clip's agent is about to act on: for each asked action word, the word the decoder would
    # say next after "<agent> <action>" (the caption's own first word), with its probability.
    anticipation: dict[str, tuple[str, float]] | None = None

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    @property
    def confidence(self) -> float:
        """Geometric mean of the word probabilities (0.0 for an empty caption)."""
        if not self.probs:
            return 0.0
        return float(math.exp(sum(math.log(max(p, 1e-12)) for p in self.probs) / len(self.probs)))


class Captioner:
    """What a captioner is at inference, whatever runs it: configs, vocabulary, backbone, and
    `caption_batch`. Subclasses (`CaptionModel` in torch, `OnnxCaptioner`) hold the same fields and
    implement `_decode`, the network's greedy or beam decoding of already subsampled features."""

    runtime: str
    vocab: Vocabulary
    model_config: ModelConfig
    train_config: TrainConfig
    backbone: dict[str, Any]  # {"name": ..., "feature_shape": [C, H, W]} as the features were made
    info: dict[str, Any]
    path: Path | None
    sha256_12: str | None  # first 12 hex digits of the .pt's SHA-256, names the model in RDF

    @property
    def clip_len(self) -> int:
        """L, the clip length the model was trained on (the default window at inference)."""
        return self.train_config.clip_len

    @property
    def frame_stride(self) -> int:
        """The model reads every k-th frame of a clip (as it was trained)."""
        return max(1, int(self.train_config.frame_stride or 1))

    @property
    def train_fps(self) -> float:
        """The frame rate of the videos it was trained on (`extra.fps`; rsk's renders and RS-RGBD: 30)."""
        return float((self.train_config.extra or {}).get("fps", TRAIN_FPS))

    def at_train_rate(self, fps: float) -> bool:
        """Whether a source of `fps` frames/s is within 25 % of the training rate (frames are read as trained: the
        training clips include slowed-down ones, and 24-25 fps cameras stay as they were)."""
        return abs(float(fps) / self.train_fps - 1.0) <= 0.25

    def window_for(self, fps: float) -> int:
        """The default clip of a source: the training clip's duration (L frames at the training rate),
        in the source's frames, so that a 10 fps camera's clip spans one second as the model's did."""
        if self.at_train_rate(fps):
            return self.clip_len
        return max(2, int(round(self.clip_len * float(fps) / self.train_fps)))

    def steps_for(self, frames: int, fps: float) -> list[int]:
        """The positions within a clip of `frames` source frames that the model reads: every k-th at the
        training rate; elsewhere the frames nearest to the training spacing (k / training fps seconds
        apart), repeated where the source is slower, so the model sees motion at the speed it learned."""
        k = self.frame_stride
        if self.at_train_rate(fps):
            return list(range(0, frames, k))
        spacing = k * float(fps) / self.train_fps  # source frames between two steps
        count = max(1, int(np.ceil(frames / spacing - 1e-9)))
        return [min(frames - 1, int(np.floor(j * spacing + 0.5))) for j in range(count)]

    def inference(self, **overrides: Any) -> InferenceConfig:
        """The settings to run this model with: its training clip length and backbone, unless
        overridden (None leaves a field at the model's default)."""
        settings = InferenceConfig(window=self.clip_len, backbone=self.backbone.get("name") or "efficientnet-lite0")
        given = {k: v for k, v in overrides.items() if v is not None}
        return dataclasses.replace(settings, **given).check()

    @property
    def iri(self) -> str | None:
        """`urn:rsk:model:<first 12 hex of the .pt's sha256>`, the model's name in the graph (the same
        on both runtimes)."""
        return f"urn:rsk:model:{self.sha256_12}" if self.sha256_12 else None

    @property
    def n_parameters(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    def use_threads(self, threads: int) -> contextlib.AbstractContextManager:
        """Run the network on `threads` CPU threads inside the block (a no-op where fixed at load)."""
        return contextlib.nullcontext()

    def _decode(self, x: np.ndarray, max_len: int, beam_size: int, follow: Sequence[int] = ()
                ) -> tuple[list[list[int]], list[list[float]], np.ndarray | None, np.ndarray | None]:  # pragma: no cover
        """x (B, T, C, H, W) float32 -> word ids, their probabilities, attention (B, T, H, W) or None, and
        with `follow` (word ids) the next-word probabilities (B, len(follow), V) after "<first word> <w>",
        decoded from the clip's own encoding, or None."""
        raise NotImplementedError

    def caption_batch(self, features: Any, frame_ranges: list[tuple[int, int]], beam_size: int = 1,
                      max_len: int | None = None, sampled: bool = False,
                      steps: Sequence[int] | None = None, anticipate: Sequence[str] = ()) -> list[Caption]:
        """features (B, L, C, H, W), one (start, end) frame range per clip -> one Caption per clip.

        With `sampled`, features are already every frame_stride-th frame of the clip, (B, T, C, H, W);
        with `steps` (Captioner.steps_for), they are the clip's frames at those positions, and each frame's
        attention map is that of the last step at or before it. With `anticipate` (action words, e.g.
        `grasp`, `point`), each Caption's `anticipation` names the word most probable after
        "<its agent> <action>" (a word of the vocabulary, not a special token) for each of them.
        """
        x = np.array(features, dtype=np.float32)  # a copy: memory maps are read-only; torch tensors convert
        if x.ndim != 5:
            raise ValueError(f"features must be (B, L, C, H, W), got shape {tuple(x.shape)}")
        if list(x.shape[2:]) != list(self.backbone.get("feature_shape", x.shape[2:])):
            raise CheckpointError(
                f"features of shape {tuple(x.shape[2:])} do not match the checkpoint's backbone "
                f"{self.backbone.get('name')} {tuple(self.backbone['feature_shape'])}; use the same backbone")
        stride = self.train_config.frame_stride
        length = frame_ranges[0][1] - frame_ranges[0][0] + 1 if frame_ranges else x.shape[1]
        if not sampled and steps is None:
            x = x[:, ::stride]  # (B, T, C, H, W), T = ceil(L / stride)
        follow = [self.vocab.index[w] for w in anticipate if w in self.vocab.index]
        ids, probs, attention, after = self._decode(np.ascontiguousarray(x), max_len or self.model_config.max_len,
                                                    beam_size, follow)
        maps = None
        if attention is not None and steps is not None:  # frame i shows the last step read at or before it
            at = np.searchsorted(np.asarray(steps), np.arange(length), side="right") - 1
            maps = attention.astype(np.float32)[:, np.clip(at, 0, attention.shape[1] - 1)]  # (B, L, H, W)
        elif attention is not None:
            maps = np.repeat(attention.astype(np.float32), stride, axis=1)[:, :length]  # (B, L, H, W)
        return [
            Caption(tokens=self.vocab.decode(ids[i] + [EOS_ID]), probs=[float(p) for p in probs[i]],
                    attention=None if maps is None else maps[i], start_frame=int(s), end_frame=int(e),
                    anticipation=self._anticipation(after[i], follow) if after is not None and ids[i] else None)
            for i, (s, e) in enumerate(frame_ranges)
        ]

    def _anticipation(self, after: np.ndarray, follow: Sequence[int]) -> dict[str, tuple[str, float]]:
        """(len(follow), V) next-word probabilities -> {action word: (most probable word, its probability)}."""
        out = {}
        for row, action in zip(after, follow):
            best = len(SPECIALS) + int(np.argmax(row[len(SPECIALS):]))  # a word, never PAD, BOS, EOS or UNK
            out[self.vocab.words[action]] = (self.vocab.words[best], float(row[best]))
        return out

    def caption(self, features: Any, start_frame: int, end_frame: int, beam_size: int = 1,
                anticipate: Sequence[str] = ()) -> Caption:
        """features (L, C, H, W) of one clip -> its Caption."""
        return self.caption_batch(np.asarray(features)[None], [(start_frame, end_frame)], beam_size,
                                  anticipate=anticipate)[0]


def default_checkpoint() -> Path:
    """The checkpoint shipped in the package (captioner/checkpoints/)."""
    resource = files("rsk.captioner") / "checkpoints" / SHIPPED
    with as_file(resource) as path:
        return Path(path)
