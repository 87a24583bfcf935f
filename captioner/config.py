"""Configuration of the captioner: the model and its training, as dataclasses with TOML presets.

    model_cfg, train_cfg = load_preset("shipped")      # captioner/presets/shipped.toml
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from rsk.errors import UsageError

# name -> (arch, attention, concat). The paper's Table I rows, plus the attention-only ablation.
VARIANTS: dict[str, tuple[str, bool, bool]] = {
    "seq2seq-concat-att": ("seq2seq", True, True),
    "seq2seq-concat": ("seq2seq", False, True),
    "seq2seq-att": ("seq2seq", True, False),
    "seq2seq": ("seq2seq", False, False),
    "ednet": ("ednet", False, False),
}


@dataclass
class ModelConfig:
    """Shape of the seq2seq captioner; saved in every checkpoint so the model rebuilds from the file."""

    arch: str = "seq2seq"  # "seq2seq" (the paper's model and its ablations) or "ednet" (the V2C baseline)
    attention: bool = True  # Bahdanau spatial attention over the H x W map; off = spatial mean pooling
    concat: bool = True  # feed [word embedding, encoder's last h] to every decoder step
    feature_dim: int = 1280  # C of the backbone's feature map (EfficientNet-Lite0: 1280)
    feature_proj: int = 0  # 1x1 projection of C to this many channels before attention; 0 = none
    hidden: int = 512  # encoder and decoder LSTM hidden size (the paper: 512)
    embed: int = 512  # word embedding size (the paper: 512)
    attn_dim: int = 512  # width of the attention MLP
    dropout: float = 0.0  # dropout on the attended features and decoder outputs
    vocab_size: int = 0  # set from the vocabulary when the model is built
    max_len: int = 15  # most words in a caption, EOS not counted (the paper: 15)

    @property
    def variant(self) -> str:
        for name, (arch, att, cat) in VARIANTS.items():
            if (arch, att, cat) == (self.arch, self.attention, self.concat):
                return name
        return f"{self.arch}{'-concat' if self.concat else ''}{'-att' if self.attention else ''}"


@dataclass
class TrainConfig:
    """How a model is trained; saved in the checkpoint beside the model config."""

    lr: float = 1e-4  # Adam learning rate (the paper: 1e-4)
    batch_size: int = 16  # clips per step (the paper: 16)
    epochs: int = 100  # most epochs (the paper: 100)
    patience: int = 10  # stop after this many epochs without a better validation loss; 0 = never
    val_fraction: float = 0.15  # share of the TRAINING videos held out for model selection
    clip_len: int = 30  # L, frames per clip (the paper: 30, stride floor(L/2))
    frame_stride: int = 1  # use every k-th frame of a clip (T = L / k); 1 = all, as in the paper
    clip_step: int = 0  # frames between the starts of TRAINING clips; 0 = floor(L/2), the authors' sampler
    seed: int = 0  # seeds the split, the initialisation and the batch order
    threads: int = 1  # torch CPU threads
    grad_clip: float = 5.0  # max gradient norm; 0 = no clipping
    backbone: str = "efficientnet-lite0"  # feature extractor, as rsk.captioner.backbone names it
    extra: dict[str, Any] = field(default_factory=dict)  # options without a field of their own (EXTRA_OPTIONS), kept in the checkpoint


@dataclass
class InferenceConfig:
    """How a trained model is run over a stream. A checkpoint gives the defaults (`window` is the
    clip length it was trained on, `backbone` the features it was trained on); flags of
    `rsk caption` override fields. Not saved with the training config: it is chosen per run."""

    window: int = 30  # L, frames per clip; a clip when the window first fills, then every floor(L/2) frames
    tail: bool = False  # also caption the frames after the last full clip (and streams shorter than L)
    backbone: str = "efficientnet-lite0"  # feature extractor, as rsk.captioner.backbone names it
    runtime: str = "onnx"  # where the backbone runs: "onnx" (onnxruntime) or "torch"
    backbone_weights: str | None = None  # weights file of a resnet50 backbone (torchvision format)
    beam_size: int = 1  # 1 = greedy decoding
    batch: int = 0  # frames per backbone batch; 0 = floor(L/2)

    def check(self) -> "InferenceConfig":
        """UsageError for settings that cannot work; self otherwise."""
        if self.window < 1:
            raise UsageError(f"--window {self.window}: must be at least 1 frame")
        if self.beam_size < 1:
            raise UsageError(f"beam size {self.beam_size}: must be at least 1")
        if self.batch < 0:
            raise UsageError(f"batch {self.batch}: must be 0 (floor(L/2)) or more frames")
        return self


# TrainConfig.extra: what each option does is in docs/training.md (Presets)
EXTRA_OPTIONS = ("attention_supervision", "feature_dropout", "label_smoothing", "pca_projection", "pca_whiten",
                 "recolour_share", "slow_motion", "val_videos", "weight_decay")


def check_extra(extra: Any, where: str) -> None:
    """A UsageError for an extra that is not a table or names an option training does not know (a typo
    would otherwise train without the option, silently)."""
    import difflib

    if not isinstance(extra, dict):
        raise UsageError(f"{where}: train extra must be a table, e.g. extra = {{ slow_motion = 2.5 }}")
    unknown = sorted(set(extra) - set(EXTRA_OPTIONS))
    if unknown:
        close = difflib.get_close_matches(unknown[0], EXTRA_OPTIONS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"{where}: unknown train extra option {unknown[0]!r}{hint}; known: {', '.join(EXTRA_OPTIONS)}")


def variant_config(name: str, base: ModelConfig | None = None) -> ModelConfig:
    """The model config of a named variant (see VARIANTS), other fields taken from `base`."""
    if name not in VARIANTS:
        raise UsageError(f"unknown variant {name!r}; choose one of {', '.join(VARIANTS)}")
    arch, attention, concat = VARIANTS[name]
    return dataclasses.replace(base or ModelConfig(), arch=arch, attention=attention, concat=concat)


def _fill(cls, table: dict[str, Any], where: str):
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(table) - names
    if unknown:
        raise UsageError(f"{where}: unknown {cls.__name__} field(s) {', '.join(sorted(unknown))}")
    if cls is TrainConfig:
        check_extra(table.get("extra", {}), where)
    return cls(**table)


def preset_names() -> list[str]:
    return sorted(p.name[:-5] for p in (files("rsk.captioner") / "presets").iterdir() if p.name.endswith(".toml"))


def load_preset(name_or_path: str | Path) -> tuple[ModelConfig, TrainConfig]:
    """Read a preset: a bundled name (`paper`, `shipped`, `tiny`) or a path to a TOML file
    with optional [model] and [train] tables."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise UsageError(f"{path}: preset file not found")
        text, where = path.read_text(), str(path)
    else:
        resource = files("rsk.captioner") / "presets" / f"{name_or_path}.toml"
        if not resource.is_file():
            raise UsageError(f"unknown preset {name_or_path!r}; choose one of {', '.join(preset_names())} or a .toml file")
        text, where = resource.read_text(), f"preset {name_or_path}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{where}: not valid TOML ({exc})") from None
    unknown = set(data) - {"model", "train"}
    if unknown:
        raise UsageError(f"{where}: unknown table(s) {', '.join(sorted(unknown))}; use [model] and [train]")
    return _fill(ModelConfig, data.get("model", {}), where), _fill(TrainConfig, data.get("train", {}), where)
