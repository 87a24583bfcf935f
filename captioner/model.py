"""The paper's captioner: spatial attention + encoder LSTM + decoder LSTM, its ablations and EDNet.

    model = load_checkpoint()                       # the shipped checkpoint (or a path)
    caption = model.caption(features, start_frame=15, end_frame=44)   # features (T, C, H, W)
    caption.text, caption.confidence, caption.attention.shape          # 'wam grasp glass_cup', 0.97, (T, H, W)

One file, one config (`ModelConfig`): `arch="seq2seq"` with `attention` and `concat` on or off gives the
four rows of the paper's Table I; `arch="ednet"` is the V2C line's baseline (spatially mean-pooled
features, a linear visual embedding, an encoder LSTM, then decode from its final state).
A checkpoint is a plain dict of tensors and JSON-like values, read with `torch.load(weights_only=True)`.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from rsk.captioner.config import ModelConfig, TrainConfig
from rsk.captioner.captions import SHIPPED, Caption, Captioner, default_checkpoint  # noqa: F401 (re-exported)
from rsk.captioner.vocab import BOS_ID, EOS_ID, PAD_ID, Vocabulary
from rsk.errors import CheckpointError

CHECKPOINT_KIND = "rsk.captioner.seq2seq"
CHECKPOINT_FORMAT = 1


class SpatialAttention(nn.Module):
    """Bahdanau (additive) attention over the H*W positions of one frame, queried by an LSTM state."""

    def __init__(self, feature_dim: int, hidden: int, attn_dim: int):
        super().__init__()
        self.key = nn.Linear(feature_dim, attn_dim)
        self.query = nn.Linear(hidden, attn_dim, bias=False)
        self.score = nn.Linear(attn_dim, 1, bias=False)

    def forward(self, keys: torch.Tensor, values: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # keys (B, N, A) = self.key(values), precomputed once per clip; values (B, N, C); h (B, Hd)
        e = self.score(torch.tanh(keys + self.query(h).unsqueeze(1))).squeeze(-1)  # (B, N)
        alpha = torch.softmax(e, dim=-1)  # (B, N)
        z = torch.bmm(alpha.unsqueeze(1), values).squeeze(1)  # (B, C)
        return z, alpha


class Seq2Seq(nn.Module):
    """Encoder over the T frames of a clip, decoder over the words; see the module docstring."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        if cfg.vocab_size <= 4:
            raise ValueError("ModelConfig.vocab_size must be set from the vocabulary")
        if cfg.arch not in ("seq2seq", "ednet"):
            raise ValueError(f"unknown arch {cfg.arch!r}")
        self.cfg = cfg
        c = cfg.feature_proj or cfg.feature_dim
        self.proj = nn.Linear(cfg.feature_dim, cfg.feature_proj) if cfg.feature_proj else None
        if cfg.arch == "ednet":
            self.visual = nn.Linear(c, cfg.hidden)
            self.encoder = nn.LSTM(cfg.hidden, cfg.hidden, batch_first=True)
        elif cfg.attention:
            self.attention = SpatialAttention(c, cfg.hidden, cfg.attn_dim)
            self.encoder_cell = nn.LSTMCell(c, cfg.hidden)
        else:
            self.encoder = nn.LSTM(c, cfg.hidden, batch_first=True)
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed, padding_idx=PAD_ID)
        self.decoder = nn.LSTM(cfg.embed + (cfg.hidden if cfg.concat else 0), cfg.hidden, batch_first=True)
        self.drop = nn.Dropout(cfg.dropout)
        self.out = nn.Linear(cfg.hidden, cfg.vocab_size)

    @property
    def uses_attention(self) -> bool:
        return self.cfg.arch == "seq2seq" and self.cfg.attention

    def encode(self, feats: torch.Tensor) -> tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor | None]:
        """feats (B, T, C, H, W) -> encoder's final (h, c), each (B, Hd); attention (B, T, H, W) or None."""
        b, t, _, hh, ww = feats.shape
        x = feats.flatten(3).transpose(2, 3)  # (B, T, N=H*W, C)
        if self.proj is not None:
            x = self.proj(x)  # (B, T, N, C')
        if not self.uses_attention:
            pooled = x.mean(dim=2)  # (B, T, C')
            if self.cfg.arch == "ednet":
                pooled = torch.relu(self.visual(pooled))  # (B, T, Hd)
            _, (h, c) = self.encoder(self.drop(pooled))  # h, c (1, B, Hd)
            return (h[0], c[0]), None
        keys = self.attention.key(x)  # (B, T, N, A): independent of the state, computed once
        h = x.new_zeros(b, self.cfg.hidden)
        c = x.new_zeros(b, self.cfg.hidden)
        alphas = []
        for i in range(t):
            z, alpha = self.attention(keys[:, i], x[:, i], h)  # z (B, C'), alpha (B, N)
            h, c = self.encoder_cell(self.drop(z), (h, c))  # (B, Hd)
            alphas.append(alpha)
        return (h, c), torch.stack(alphas, 1).view(b, t, hh, ww)  # attention (B, T, H, W)

    def _step_inputs(self, words: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        # words (B, K) -> decoder inputs (B, K, E [+ Hd]): the paper's [s_{k-1}, h_tL] when concat is on
        emb = self.embed(words)  # (B, K, E)
        if self.cfg.concat:
            emb = torch.cat([emb, context.unsqueeze(1).expand(-1, emb.size(1), -1)], dim=-1)
        return emb

    def forward(self, feats: torch.Tensor, words_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Teacher forcing. feats (B, T, C, H, W), words_in (B, K) = BOS + target[:-1]
        -> logits (B, K, V), attention (B, T, H, W) or None."""
        (h, c), attention = self.encode(feats)
        out, _ = self.decoder(self._step_inputs(words_in, h), (h.unsqueeze(0), c.unsqueeze(0)))  # (B, K, Hd)
        return self.out(self.drop(out)), attention

    def _logits(self, out: torch.Tensor) -> torch.Tensor:
        # out (B, Hd) -> (B, V); PAD and BOS are never a valid next word
        logits = self.out(out)
        logits[:, PAD_ID] = float("-inf")
        logits[:, BOS_ID] = float("-inf")
        return logits

    def greedy(self, feats: torch.Tensor, max_len: int, encoded=None
               ) -> tuple[list[list[int]], list[list[float]], torch.Tensor | None]:
        """Most probable word at each step, up to max_len words or EOS -> ids, probs, attention
        (`encoded`: what self.encode(feats) returns, when already computed)."""
        (h, c), attention = encoded if encoded is not None else self.encode(feats)
        b = feats.size(0)
        context, state = h, (h.unsqueeze(0), c.unsqueeze(0))
        word = torch.full((b, 1), BOS_ID, dtype=torch.long, device=feats.device)
        ids: list[list[int]] = [[] for _ in range(b)]
        probs: list[list[float]] = [[] for _ in range(b)]
        done = [False] * b
        for _ in range(max_len + 1):
            out, state = self.decoder(self._step_inputs(word, context), state)  # out (B, 1, Hd)
            p = torch.softmax(self._logits(out[:, 0]), dim=-1)  # (B, V)
            best_p, best = p.max(dim=-1)  # (B,)
            for i in range(b):
                if done[i]:
                    continue
                if best[i].item() == EOS_ID or len(ids[i]) == max_len:
                    done[i] = True
                    continue
                ids[i].append(int(best[i]))
                probs[i].append(float(best_p[i]))
            if all(done):
                break
            word = best.unsqueeze(1)
        return ids, probs, attention

    def beam(self, feats: torch.Tensor, max_len: int, beam_size: int, encoded=None
             ) -> tuple[list[list[int]], list[list[float]], torch.Tensor | None]:
        """Beam search per clip; hypotheses ranked by mean word log-probability (EOS included)."""
        (h_all, c_all), attention = encoded if encoded is not None else self.encode(feats)
        results_ids, results_probs = [], []
        for i in range(feats.size(0)):
            context = h_all[i : i + 1]
            # each hypothesis: (sum log p, ids, probs, state)
            beams = [(0.0, [], [], (h_all[i : i + 1].unsqueeze(0), c_all[i : i + 1].unsqueeze(0)))]
            finished: list[tuple[float, list[int], list[float]]] = []
            for step in range(max_len + 1):
                words = torch.tensor([[b[1][-1] if b[1] else BOS_ID] for b in beams], device=feats.device)  # (k, 1)
                h = torch.cat([b[3][0] for b in beams], dim=1)  # (1, k, Hd)
                c = torch.cat([b[3][1] for b in beams], dim=1)
                out, (h, c) = self.decoder(self._step_inputs(words, context.expand(len(beams), -1)), (h, c))
                logp = torch.log_softmax(self._logits(out[:, 0]), dim=-1)  # (k, V)
                if step == max_len:  # every hypothesis has max_len words: it ends here
                    for j, (score, seq, ps, _) in enumerate(beams):
                        finished.append(((score + float(logp[j, EOS_ID])) / (len(seq) + 1), seq, ps))
                    break
                candidates = []
                for j, (score, seq, ps, _) in enumerate(beams):
                    top_lp, top_id = logp[j].topk(min(beam_size, logp.size(1)))
                    for lp, w in zip(top_lp.tolist(), top_id.tolist()):
                        candidates.append((score + lp, seq, ps, j, w, lp))
                candidates.sort(key=lambda x: -x[0])
                beams_next = []
                for total, seq, ps, j, w, lp in candidates[:beam_size]:  # EOS takes a slot too
                    if w == EOS_ID:
                        finished.append((total / (len(seq) + 1), seq, ps))
                    else:
                        beams_next.append((total, seq + [w], ps + [math.exp(lp)], (h[:, j : j + 1], c[:, j : j + 1])))
                if not beams_next:
                    break
                beams = beams_next
            best = max(finished, key=lambda x: x[0]) if finished else (0.0, beams[0][1], beams[0][2])
            results_ids.append(best[1])
            results_probs.append(best[2])
        return results_ids, results_probs, attention

    def after(self, h: torch.Tensor, c: torch.Tensor, first: torch.Tensor, follow: torch.Tensor) -> torch.Tensor:
        """Next-word probabilities (B, F, V) after BOS, `first` (B,) and each word of `follow` (F,), from the
        encoder's final state h, c (B, Hd): what the decoder would say next after "<first> <follow_j>"."""
        b, f = h.size(0), follow.numel()
        words = torch.stack([torch.full_like(first, BOS_ID), first], 1)  # (B, 2)
        _, (hs, cs) = self.decoder(self._step_inputs(words, h), (h.unsqueeze(0), c.unsqueeze(0)))
        out, _ = self.decoder(self._step_inputs(follow.repeat(b).unsqueeze(1), h.repeat_interleave(f, 0)),
                              (hs.repeat_interleave(f, 1), cs.repeat_interleave(f, 1)))
        return torch.softmax(self._logits(out[:, 0]), dim=-1).view(b, f, -1)


@dataclass
class CaptionModel(Captioner):
    """A trained captioner in PyTorch: network, vocabulary, configs, backbone (the reference runtime;
    `rsk.captioner.runtime.OnnxCaptioner` is the same model on onnxruntime)."""

    net: Seq2Seq
    vocab: Vocabulary
    model_config: ModelConfig
    train_config: TrainConfig
    backbone: dict[str, Any]  # {"name": ..., "feature_shape": [C, H, W]} as the features were made
    info: dict[str, Any] = field(default_factory=dict)  # epoch, validation loss, history, ...
    path: Path | None = None
    sha256_12: str | None = None  # first 12 hex digits of the file's SHA-256, names the model in RDF
    sha256: str | None = None  # the whole SHA-256 of the file it was loaded from
    runtime: str = field(default="torch", init=False)

    @property
    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.net.parameters())

    @contextlib.contextmanager
    def use_threads(self, threads: int):
        # Under contention torch's own thread pool made an LSTM step of hidden 16 cost 5 ms instead of 0.1.
        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            yield
        finally:
            torch.set_num_threads(before)

    @torch.inference_mode()
    def _decode(self, x: np.ndarray, max_len: int, beam_size: int, follow=()):
        self.net.eval()
        feats = torch.from_numpy(x)  # (B, T, C, H, W)
        encoded = self.net.encode(feats)
        if beam_size <= 1:
            ids, probs, attention = self.net.greedy(feats, max_len, encoded)
        else:
            ids, probs, attention = self.net.beam(feats, max_len, beam_size, encoded)
        after = None
        if len(follow):
            (h, c), _ = encoded
            first = torch.tensor([seq[0] if seq else EOS_ID for seq in ids], dtype=torch.long)
            after = self.net.after(h, c, first, torch.tensor(list(follow), dtype=torch.long)).float().cpu().numpy()
        return ids, probs, None if attention is None else attention.float().cpu().numpy(), after


def checkpoint_dict(net: Seq2Seq, vocab: Vocabulary, train_config: TrainConfig, backbone: dict[str, Any],
                    info: dict[str, Any] | None = None, fp16: bool = False,
                    optimizer: dict | None = None) -> dict[str, Any]:
    """Everything a checkpoint holds, as values `torch.load(weights_only=True)` accepts."""
    state = {k: (v.half() if fp16 and v.is_floating_point() else v).detach().cpu().clone()
             for k, v in net.state_dict().items()}
    ckpt = {
        "kind": CHECKPOINT_KIND,
        "format": CHECKPOINT_FORMAT,
        "model_config": dataclasses.asdict(net.cfg),
        "train_config": dataclasses.asdict(train_config),
        "vocab": vocab.to_list(),
        "backbone": dict(backbone),
        "info": dict(info or {}),
        "state_dict": state,
    }
    if optimizer is not None:
        ckpt["optimizer"] = optimizer
    return ckpt


def save_checkpoint(path: Path, ckpt: dict[str, Any]) -> None:
    """Write atomically: a killed run never leaves half a checkpoint."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The raw checkpoint dict, checked to be one of ours; CheckpointError otherwise."""
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found (train one with `rsk train` or omit --checkpoint)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a foreign file; all mean the same to a user
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({reason[:120]}); "
                              "pass a file written by `rsk train`") from None
    if not isinstance(ckpt, dict) or ckpt.get("kind") != CHECKPOINT_KIND:
        raise CheckpointError(f"{path}: a torch file but not an rsk captioner checkpoint "
                              "(no kind 'rsk.captioner.seq2seq'); pass a file written by `rsk train`")
    if ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: checkpoint format {ckpt.get('format')} is not {CHECKPOINT_FORMAT}; "
                              "retrain it with this version of rsk")
    return ckpt


def model_from_checkpoint(ckpt: dict[str, Any], path: Path | None = None) -> CaptionModel:
    where = path or "checkpoint"
    try:
        model_config = ModelConfig(**ckpt["model_config"])
        train_config = TrainConfig(**ckpt["train_config"])
        vocab = Vocabulary(ckpt["vocab"])
        net = Seq2Seq(model_config)
        net.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()})
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        reason = str(exc).strip().splitlines()[0]
        raise CheckpointError(f"{where}: checkpoint does not match the model ({reason[:160]}); "
                              "retrain it with this version of rsk") from None
    if len(vocab) != model_config.vocab_size:
        raise CheckpointError(f"{where}: vocabulary of {len(vocab)} words but the model expects "
                              f"{model_config.vocab_size}; the file is damaged")
    net.eval()
    return CaptionModel(net, vocab, model_config, train_config, dict(ckpt.get("backbone", {})),
                        dict(ckpt.get("info", {})), path)


def load_checkpoint(path: str | Path | None = None) -> CaptionModel:
    """Rebuild a CaptionModel from a checkpoint file alone (the shipped one when path is None)."""
    path = Path(path) if path is not None else default_checkpoint()
    model = model_from_checkpoint(read_checkpoint(path), path)
    model.sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
    model.sha256_12 = model.sha256[:12]
    return model
