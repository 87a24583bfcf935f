"""Export a torch captioner to its ONNX form (see rsk.captioner.runtime), so inference needs no torch.

    export_captioner(load_checkpoint("build/model/best.pt"), Path("build/model/best.onnx.zip"))

The two graphs are the network's own modules traced one step at a time: the encoder step (projection,
attention, LSTM cell, or the mean-pooled LSTM of the variants without attention) and the decoder step
(embedding, [word, context] concat, LSTM, output layer, log-softmax with PAD and BOS excluded).
"""
from __future__ import annotations

import dataclasses
import io
import json
import os
import warnings
import zipfile
from pathlib import Path

import torch
from torch import nn

from rsk.captioner.model import CaptionModel, Seq2Seq
from rsk.captioner.captions import EXPORT_FORMAT, EXPORT_KIND, ONNX_OPSET
from rsk.captioner.vocab import BOS_ID, PAD_ID


class EncodeStep(nn.Module):
    """One frame through the encoder: (B, C, H, W), h, c -> h, c[, attention (B, H, W)]."""

    def __init__(self, net: Seq2Seq):
        super().__init__()
        self.net = net

    def forward(self, frame, h, c):
        net = self.net
        x = frame.flatten(2).transpose(1, 2)  # (B, N=H*W, C)
        if net.proj is not None:
            x = net.proj(x)  # (B, N, C')
        if net.uses_attention:
            z, alpha = net.attention(net.attention.key(x), x, h)  # z (B, C'), alpha (B, N)
            h, c = net.encoder_cell(z, (h, c))  # (B, Hd)
            return h, c, alpha.reshape(frame.shape[0], frame.shape[2], frame.shape[3])  # (B, H, W)
        pooled = x.mean(dim=1)  # (B, C')
        if net.cfg.arch == "ednet":
            pooled = torch.relu(net.visual(pooled))  # (B, Hd)
        _, (h, c) = net.encoder(pooled.unsqueeze(1), (h.unsqueeze(0), c.unsqueeze(0)))  # (1, B, Hd)
        return h[0], c[0]


class DecodeStep(nn.Module):
    """One word through the decoder: word (B,), context (B, Hd), h, c -> log p (B, V), h, c."""

    def __init__(self, net: Seq2Seq):
        super().__init__()
        self.net = net
        mask = torch.zeros(net.cfg.vocab_size)
        mask[PAD_ID] = mask[BOS_ID] = float("-inf")  # never a valid next word (Seq2Seq._logits)
        self.register_buffer("mask", mask)

    def forward(self, word, context, h, c):
        net = self.net
        out, (h, c) = net.decoder(net._step_inputs(word.unsqueeze(1), context), (h.unsqueeze(0), c.unsqueeze(0)))
        logits = net.out(out[:, 0]) + self.mask  # (B, V)
        return torch.log_softmax(logits, dim=-1), h[0], c[0]


def _onnx_bytes(module: nn.Module, args: tuple, inputs: list[str], outputs: list[str]) -> bytes:
    buffer = io.BytesIO()
    batch = {name: {0: "batch"} for name in inputs + outputs}
    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), args, buffer, input_names=inputs, output_names=outputs,
                          dynamic_axes=batch, opset_version=ONNX_OPSET, dynamo=False)
    return buffer.getvalue()


def export_captioner(model: CaptionModel, path: Path) -> Path:
    """Write the ONNX form of `model` (loaded from a .pt, so it knows the file's hash) to `path`, atomically."""
    if model.sha256 is None:
        raise ValueError("export a model loaded from its checkpoint file (load_checkpoint), which knows its hash")
    net = model.net.eval()
    cfg = net.cfg
    c, hh, ww = (int(d) for d in model.backbone.get("feature_shape", (cfg.feature_dim, 7, 7)))
    state = torch.zeros(1, cfg.hidden)
    encode_outputs = ["h_next", "c_next"] + (["attention"] if net.uses_attention else [])
    encode = _onnx_bytes(EncodeStep(net), (torch.zeros(1, c, hh, ww), state, state), ["frame", "h", "c"], encode_outputs)
    decode = _onnx_bytes(DecodeStep(net), (torch.full((1,), BOS_ID, dtype=torch.long), state, state, state),
                         ["word", "context", "h", "c"], ["logp", "h_next", "c_next"])
    meta = {
        "kind": EXPORT_KIND,
        "format": EXPORT_FORMAT,
        "source_sha256": model.sha256,
        "source_name": model.path.name if model.path is not None else None,
        "opset": ONNX_OPSET,
        "torch": torch.__version__,
        "parameters": model.n_parameters,
        "model_config": dataclasses.asdict(model.model_config),
        "train_config": dataclasses.asdict(model.train_config),
        "vocab": model.vocab.to_list(),
        "backbone": dict(model.backbone),
        "info": dict(model.info),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w") as archive:
        for name, data in (("checkpoint.json", json.dumps(meta, indent=1).encode()), ("encode_step.onnx", encode),
                           ("decode_step.onnx", decode)):
            # a fixed date: the same checkpoint gives the same bytes
            archive.writestr(zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
    os.replace(tmp, path)
    return path
