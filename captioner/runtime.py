"""The captioner at inference, on either runtime: onnxruntime by default (no torch), or PyTorch.

    model = load_captioner()                                # the shipped checkpoint on onnxruntime
    caption = model.caption(features, start_frame=15, end_frame=44)    # features (L, C, H, W)
    caption.text, caption.confidence, caption.attention.shape           # as the torch model gives them

A checkpoint (`.pt`, written by `rsk train`) is exported once to its ONNX form, a zip archive
(`.onnx.zip`) of two graphs and a JSON description:
- `encode_step.onnx`: one frame's features (B, C, H, W) and the encoder state (h, c) -> the next
  state and, for models with attention, the frame's attention map (B, H, W);
- `decode_step.onnx`: the previous word (B,), the encoder's last h (the concat context), the
  decoder state -> log-probabilities of the next word (B, V) and the next state;
- `checkpoint.json`: what the `.pt` says besides its weights (configs, vocabulary, backbone, info)
  and the SHA-256 of the `.pt` it was made from.
Per-step graphs keep the clip length and the caption length free (a tail clip is shorter), and the
decoding loops (greedy and beam) run here in numpy, step for step as `Seq2Seq.greedy` and
`Seq2Seq.beam` run them in torch. Where the export is found, in order: beside the `.pt` (same stem,
`best.pt` -> `best.onnx.zip`: `rsk train` writes it, and the shipped checkpoint carries one), then in
the cache ($RSK_CACHE_DIR or ~/.cache/rsk, keyed by the `.pt`'s hash, as the backbone's ONNX file
is); with torch installed a missing export is made once into the cache. Without torch (`pip install
rsk`, no `train` extra) a `.pt` without its export cannot be read: pass the `.onnx.zip`.
"""
from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rsk.captioner.backbone import cache_dir, cpu_session, file_sha256
from rsk.captioner.captions import (EXPORT_FORMAT, EXPORT_KIND, EXPORT_SUFFIX, ONNX_OPSET, SHIPPED,  # noqa: F401
                                    Caption, Captioner, default_checkpoint)
from rsk.captioner.config import ModelConfig, TrainConfig
from rsk.captioner.vocab import BOS_ID, EOS_ID, Vocabulary
from rsk.errors import CheckpointError, UsageError

RUNTIMES = ("onnx", "torch")
# ONNX and torch agree to float32 rounding (measured on the shipped checkpoint over 200 random clips:
# word probabilities within 2e-6, attention within 1e-6); the tests hold them to these bounds
PROB_TOLERANCE = 1e-4
ATTENTION_TOLERANCE = 1e-4


@dataclass
class OnnxCaptioner(Captioner):
    """A checkpoint's ONNX export run by onnxruntime: the same captions and attention as CaptionModel."""

    vocab: Vocabulary
    model_config: ModelConfig
    train_config: TrainConfig
    backbone: dict[str, Any]
    info: dict[str, Any]
    path: Path | None
    sha256_12: str | None
    encode_step: Any  # onnxruntime.InferenceSession
    decode_step: Any
    parameters: int = 0
    source: Path | None = None  # the .pt it stands for, when loaded through one
    runtime: str = field(default="onnx", init=False)

    @property
    def n_parameters(self) -> int:
        return self.parameters

    @property
    def uses_attention(self) -> bool:
        return self.model_config.arch == "seq2seq" and self.model_config.attention

    def _encode(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        # x (B, T, C, H, W) -> final h, c (B, Hd) and attention (B, T, H, W); one graph call per frame
        b, t, _, hh, ww = x.shape
        h = np.zeros((b, self.model_config.hidden), np.float32)
        c = np.zeros_like(h)
        maps = []
        for i in range(t):
            out = self.encode_step.run(None, {"frame": np.ascontiguousarray(x[:, i]), "h": h, "c": c})
            h, c = out[0], out[1]
            if self.uses_attention:
                maps.append(out[2])  # (B, H, W)
        return h, c, (np.stack(maps, 1) if maps else None)

    def __post_init__(self) -> None:
        # a model without concat has no context input (the exporter drops unused inputs)
        self._decode_inputs = {i.name for i in self.decode_step.get_inputs()}

    def _step(self, words: np.ndarray, context: np.ndarray, h: np.ndarray, c: np.ndarray):
        feeds = {"word": words.astype(np.int64), "context": context, "h": h, "c": c}
        logp, h, c = self.decode_step.run(None, {k: v for k, v in feeds.items() if k in self._decode_inputs})
        return logp, h, c  # (B, V) log-probabilities with PAD and BOS at -inf, next state

    def _decode(self, x, max_len, beam_size, follow=()):
        h, c, attention = self._encode(x)
        if beam_size <= 1:
            ids, probs = self._greedy(h, c, max_len)
        else:
            ids, probs = self._beam(h, c, max_len, beam_size)
        return ids, probs, attention, self._after(h, c, ids, follow) if len(follow) else None

    def _after(self, h: np.ndarray, c: np.ndarray, ids: list[list[int]], follow) -> np.ndarray:
        """Next-word probabilities (B, F, V) after BOS, each clip's first word and each of `follow`,
        from the encoder's final state (h, c) (as Seq2Seq.after)."""
        b, f = h.shape[0], len(follow)
        context = h
        _, h1, c1 = self._step(np.full((b,), BOS_ID, np.int64), context, h, c)
        first = np.array([seq[0] if seq else EOS_ID for seq in ids], np.int64)
        _, h2, c2 = self._step(first, context, h1, c1)
        logp, _, _ = self._step(np.tile(np.asarray(follow, np.int64), b), np.repeat(context, f, axis=0),
                                np.repeat(h2, f, axis=0), np.repeat(c2, f, axis=0))
        return np.exp(logp).reshape(b, f, -1)

    def _greedy(self, h: np.ndarray, c: np.ndarray, max_len: int) -> tuple[list[list[int]], list[list[float]]]:
        """Most probable word at each step, up to max_len words or EOS (as Seq2Seq.greedy)."""
        b = h.shape[0]
        context = h
        word = np.full((b,), BOS_ID, np.int64)
        ids: list[list[int]] = [[] for _ in range(b)]
        probs: list[list[float]] = [[] for _ in range(b)]
        done = [False] * b
        for _ in range(max_len + 1):
            logp, h, c = self._step(word, context, h, c)
            best = logp.argmax(axis=-1)  # (B,)
            best_p = np.exp(logp[np.arange(b), best])
            for i in range(b):
                if done[i]:
                    continue
                if int(best[i]) == EOS_ID or len(ids[i]) == max_len:
                    done[i] = True
                    continue
                ids[i].append(int(best[i]))
                probs[i].append(float(best_p[i]))
            if all(done):
                break
            word = best
        return ids, probs

    def _beam(self, h_all: np.ndarray, c_all: np.ndarray, max_len: int, beam_size: int
              ) -> tuple[list[list[int]], list[list[float]]]:
        """Beam search per clip; hypotheses ranked by mean word log-probability, EOS included (as Seq2Seq.beam)."""
        results_ids, results_probs = [], []
        for i in range(h_all.shape[0]):
            context = h_all[i : i + 1]  # (1, Hd)
            beams = [(0.0, [], [], (h_all[i : i + 1], c_all[i : i + 1]))]  # (sum log p, ids, probs, state)
            finished: list[tuple[float, list[int], list[float]]] = []
            for step in range(max_len + 1):
                words = np.array([b[1][-1] if b[1] else BOS_ID for b in beams], np.int64)  # (k,)
                h = np.concatenate([b[3][0] for b in beams])  # (k, Hd)
                c = np.concatenate([b[3][1] for b in beams])
                logp, h, c = self._step(words, np.repeat(context, len(beams), axis=0), h, c)  # (k, V)
                if step == max_len:  # every hypothesis has max_len words: it ends here
                    for j, (score, seq, ps, _) in enumerate(beams):
                        finished.append(((score + float(logp[j, EOS_ID])) / (len(seq) + 1), seq, ps))
                    break
                candidates = []
                k = min(beam_size, logp.shape[1])
                for j, (score, seq, ps, _) in enumerate(beams):
                    top = np.argsort(-logp[j], kind="stable")[:k]
                    for w in top.tolist():
                        lp = float(logp[j, w])
                        candidates.append((score + lp, seq, ps, j, w, lp))
                candidates.sort(key=lambda x: -x[0])
                beams_next = []
                for total, seq, ps, j, w, lp in candidates[:beam_size]:  # EOS takes a slot too
                    if w == EOS_ID:
                        finished.append((total / (len(seq) + 1), seq, ps))
                    else:
                        beams_next.append((total, seq + [w], ps + [math.exp(lp)], (h[j : j + 1], c[j : j + 1])))
                if not beams_next:
                    break
                beams = beams_next
            best = max(finished, key=lambda x: x[0]) if finished else (0.0, beams[0][1], beams[0][2])
            results_ids.append(best[1])
            results_probs.append(best[2])
        return results_ids, results_probs


def export_path(checkpoint: Path) -> Path:
    """Where `rsk train` writes a checkpoint's ONNX form: beside it, `best.pt` -> `best.onnx.zip`."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(checkpoint.stem + EXPORT_SUFFIX)


def cached_export_path(sha256: str) -> Path:
    """The cache file of the export of a `.pt` with this SHA-256."""
    return cache_dir() / f"captioner-{sha256[:16]}-opset{ONNX_OPSET}{EXPORT_SUFFIX}"


def read_export(path: Path) -> dict[str, Any]:
    """checkpoint.json of an ONNX export, checked to be one of ours; CheckpointError otherwise."""
    try:
        with zipfile.ZipFile(path) as archive:
            meta = json.loads(archive.read("checkpoint.json"))
    except FileNotFoundError:
        raise CheckpointError(f"{path}: ONNX export not found") from None
    except (zipfile.BadZipFile, KeyError, OSError, ValueError, RecursionError) as exc:
        raise CheckpointError(f"{path}: not an rsk ONNX export ({str(exc).splitlines()[0][:120]}); "
                              "export the .pt again (a run of `rsk caption --checkpoint FILE.pt` with torch does it)") from None
    if not isinstance(meta, dict) or meta.get("kind") != EXPORT_KIND:
        raise CheckpointError(f"{path}: a zip archive but not an rsk captioner export (no kind {EXPORT_KIND!r})")
    if meta.get("format") != EXPORT_FORMAT:
        raise CheckpointError(f"{path}: export format {meta.get('format')} is not {EXPORT_FORMAT}; export the .pt again")
    return meta


def load_export(path: Path, threads: int | None = 1, source: Path | None = None) -> OnnxCaptioner:
    """An OnnxCaptioner from an `.onnx.zip` file."""
    meta = read_export(path)
    try:
        with zipfile.ZipFile(path) as archive:
            encode_step, decode_step = (cpu_session(archive.read(name), threads) for name in ("encode_step.onnx", "decode_step.onnx"))
        model_config = ModelConfig(**meta["model_config"])
        train_config = TrainConfig(**meta["train_config"])
        vocab = Vocabulary(meta["vocab"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: export does not match this version of rsk ({str(exc).splitlines()[0][:120]}); "
                              "export the .pt again") from None
    except Exception as exc:  # onnxruntime's own error types for a damaged graph
        raise CheckpointError(f"{path}: onnxruntime cannot load the graphs ({str(exc).splitlines()[0][:120]}); "
                              "export the .pt again") from None
    return OnnxCaptioner(vocab, model_config, train_config, dict(meta.get("backbone", {})), dict(meta.get("info", {})),
                         source or Path(path), meta["source_sha256"][:12], encode_step, decode_step,
                         int(meta.get("parameters", 0)), source)


def _torch_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("torch") is not None


def require_torch(what: str) -> None:
    """A UsageError naming the install that has torch, where this one has not (`pip install rsk`
    without the train extra)."""
    if not _torch_available():
        raise UsageError(f"{what} needs PyTorch: pip install 'rsk[train]' (captioning and evaluation run without it)")


def find_export(checkpoint: Path, sha256: str) -> Path | None:
    """The export of the `.pt` with this hash: beside it, else in the cache; None if neither holds it."""
    for candidate in (export_path(checkpoint), cached_export_path(sha256)):
        if candidate.is_file():
            try:
                if read_export(candidate).get("source_sha256") == sha256:
                    return candidate
            except CheckpointError:
                continue  # a stale or damaged file: made again below, where torch is
    return None


def onnx_captioner(checkpoint: Path, threads: int | None = 1) -> OnnxCaptioner:
    """The ONNX form of a `.pt` checkpoint: found beside it or in the cache, else exported once (torch)."""
    if not checkpoint.is_file():
        raise CheckpointError(f"{checkpoint}: checkpoint not found (train one with `rsk train` or omit --checkpoint)")
    sha = file_sha256(checkpoint)
    found = find_export(checkpoint, sha)
    if found is not None:
        try:
            return load_export(found, threads, source=checkpoint)
        except CheckpointError:
            if found != cached_export_path(sha) or not _torch_available():
                raise
            found = None  # the cache's copy is damaged (its graphs do not load): made again below
    if found is None:
        if not _torch_available():
            raise CheckpointError(
                f"{checkpoint}: no ONNX export beside it ({export_path(checkpoint).name}) or in the cache, and torch is "
                "not installed to make one; copy the .onnx.zip `rsk train` wrote beside the .pt, or install "
                "rsk[train] once")
        from rsk.captioner.export import export_captioner
        from rsk.captioner.model import load_checkpoint

        found = cached_export_path(sha)
        try:
            export_captioner(load_checkpoint(checkpoint), found)
        except OSError:  # a read-only cache: export into a private temporary folder instead
            import tempfile

            found = Path(tempfile.mkdtemp(prefix="rsk-onnx-")) / found.name
            export_captioner(load_checkpoint(checkpoint), found)
    return load_export(found, threads, source=checkpoint)


def load_captioner(path: str | Path | None = None, runtime: str = "onnx", threads: int | None = 1) -> Captioner:
    """A captioner from a checkpoint (`.pt`) or its export (`.onnx.zip`); the shipped one when None.

    runtime "onnx" (default) needs no torch; "torch" runs the `.pt` in PyTorch (the reference).
    `threads` is onnxruntime's thread count for the network (1: the backbone owns the cores).
    """
    if runtime not in RUNTIMES:
        raise UsageError(f"unknown runtime {runtime!r}; choose one of {', '.join(RUNTIMES)}")
    path = Path(path) if path is not None else default_checkpoint()
    is_export = path.name.endswith(EXPORT_SUFFIX)
    if runtime == "torch":
        if is_export:
            raise UsageError(f"{path}: an ONNX export runs on --runtime onnx only; pass the .pt for torch")
        require_torch("--runtime torch")
        from rsk.captioner.model import load_checkpoint

        return load_checkpoint(path)
    if is_export:
        return load_export(path, threads)
    return onnx_captioner(path, threads)
