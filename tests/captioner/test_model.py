"""The seq2seq captioner: shapes of every variant, a tiny model overfits to exact captions, checkpoints."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rsk.captioner.config import VARIANTS, ModelConfig, TrainConfig, variant_config
from rsk.captioner.model import Caption, Seq2Seq, checkpoint_dict, load_checkpoint, save_checkpoint
from rsk.captioner.vocab import BOS_ID, EOS_ID, PAD_ID, Vocabulary
from rsk.errors import CheckpointError

CAPTIONS = ["wam grasp glass_cup", "human pour cold_water from glass_cup to centric_bowl",
            "wam release glass_cup", "human hold paper_cup"]
TINY = ModelConfig(feature_dim=8, hidden=32, embed=16, attn_dim=16, max_len=10)


def tiny_data(seed: int = 0):
    """Four clips (T=4, C=8, 3x3): each caption has its own frame pattern at its own place."""
    rng = np.random.default_rng(seed)
    feats = rng.normal(0, 0.1, (len(CAPTIONS), 4, 8, 3, 3)).astype(np.float32)
    for i in range(len(CAPTIONS)):
        feats[i, :, i, i % 3, i // 3] += 3.0
    return torch.from_numpy(feats)


_FITTED: dict = {}


def fit(cfg: ModelConfig, steps: int = 150) -> tuple[Seq2Seq, Vocabulary]:
    """Train on the four clips (cached per config: the overfit and round-trip tests share one fit)."""
    key = (repr(cfg), steps)
    if key not in _FITTED:
        _FITTED[key] = _fit(cfg, steps)
    return _FITTED[key]


def _fit(cfg: ModelConfig, steps: int) -> tuple[Seq2Seq, Vocabulary]:
    torch.set_num_threads(1)  # tiny tensors: a second thread only waits on a busy machine
    torch.manual_seed(0)
    vocab = Vocabulary.build(CAPTIONS)
    cfg = dataclasses.replace(cfg, vocab_size=len(vocab))
    net = Seq2Seq(cfg)
    feats = tiny_data()
    targets = [vocab.encode(c, cfg.max_len) for c in CAPTIONS]
    k = max(map(len, targets))
    target = torch.tensor([t + [PAD_ID] * (k - len(t)) for t in targets])
    words_in = torch.cat([torch.full((len(CAPTIONS), 1), BOS_ID), target[:, :-1]], 1)
    opt = torch.optim.Adam(net.parameters(), lr=2e-2)
    for _ in range(steps):
        logits, _ = net(feats, words_in)
        loss = torch.nn.functional.cross_entropy(logits.reshape(-1, len(vocab)), target.reshape(-1), ignore_index=PAD_ID)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net.eval(), vocab


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_shapes(variant):
    cfg = variant_config(variant, dataclasses.replace(TINY, vocab_size=12))
    net = Seq2Seq(cfg)
    logits, attention = net(torch.randn(2, 5, 8, 3, 4), torch.randint(0, 12, (2, 6)))
    assert logits.shape == (2, 6, 12)
    if cfg.arch == "seq2seq" and cfg.attention:
        assert attention.shape == (2, 5, 3, 4)
        assert torch.allclose(attention.sum((2, 3)), torch.ones(2, 5))
    else:
        assert attention is None


@pytest.mark.parametrize("variant", ["seq2seq-concat-att", "ednet"])
def test_tiny_model_overfits_to_exact_captions(variant):
    net, vocab = fit(variant_config(variant, TINY))
    with torch.inference_mode():
        ids, probs, _ = net.greedy(tiny_data(), max_len=10)
        beam_ids, _, _ = net.beam(tiny_data(), max_len=10, beam_size=3)
    assert [" ".join(vocab.decode(i + [EOS_ID])) for i in ids] == CAPTIONS
    assert [" ".join(vocab.decode(i + [EOS_ID])) for i in beam_ids] == CAPTIONS
    assert all(len(p) == len(c.split()) for p, c in zip(probs, CAPTIONS))
    assert all(0.5 < x <= 1.0 for p in probs for x in p)


def test_greedy_stops_at_max_len_without_eos():
    cfg = dataclasses.replace(TINY, vocab_size=9)
    net = Seq2Seq(cfg).eval()
    with torch.no_grad():  # a model that never says EOS
        net.out.bias.fill_(0)
        net.out.weight.fill_(0)
        net.out.bias[5] = 10.0
        ids, probs, _ = net.greedy(torch.randn(1, 3, 8, 3, 3), max_len=4)
    assert ids == [[5, 5, 5, 5]] and len(probs[0]) == 4


def test_caption_confidence_and_text():
    cap = Caption(["wam", "grasp"], [0.9, 0.4], None, 15, 44)
    assert cap.text == "wam grasp"
    assert cap.confidence == pytest.approx(0.6)
    assert Caption([], [], None, 0, 29).confidence == 0.0


def test_checkpoint_round_trip(tmp_path):
    net, vocab = fit(variant_config("seq2seq-concat-att", TINY), steps=150)
    path = tmp_path / "m.pt"
    backbone = {"name": "test", "feature_shape": [8, 3, 3]}
    save_checkpoint(path, checkpoint_dict(net, vocab, TrainConfig(clip_len=4), backbone, {"epoch": 3}, fp16=True))
    model = load_checkpoint(path)
    assert model.vocab == vocab and model.model_config == net.cfg and model.info["epoch"] == 3
    assert model.train_config.clip_len == 4 and len(model.sha256_12) == 12
    captions = model.caption_batch(tiny_data().numpy(), [(0, 3)] * 4)
    assert [c.text for c in captions] == CAPTIONS
    assert captions[0].attention.shape == (4, 3, 3) and (captions[0].start_frame, captions[0].end_frame) == (0, 3)
    one = model.caption(tiny_data()[1], 15, 18)
    assert one.text == CAPTIONS[1] and one.end_frame == 18
    with pytest.raises(CheckpointError, match="do not match the checkpoint's backbone"):
        model.caption(torch.zeros(4, 8, 2, 2), 0, 3)


def test_wrong_kind_of_checkpoint(tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint") as err:
        load_checkpoint(text)
    assert "\n" not in str(err.value)
    other = tmp_path / "other.pt"
    torch.save({"weight": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not an rsk captioner checkpoint"):
        load_checkpoint(other)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")
    net, vocab = fit(variant_config("seq2seq", TINY), steps=1)
    ckpt = checkpoint_dict(net, vocab, TrainConfig(), {"name": "t", "feature_shape": [8, 3, 3]})
    ckpt["state_dict"].pop("out.bias")
    torch.save(ckpt, other)
    with pytest.raises(CheckpointError, match="does not match the model"):
        load_checkpoint(other)
