"""Small real media for the captioner tests: videos, GIFs, frame folders, a tiny random captioner.

    path = write_video(tmp_path / "v.mp4", n=45)       # 45 distinct 64 x 48 frames at 30 fps
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
# The exported ONNX backbone is cached in the checkout (git-ignored), so only the first run exports it.
os.environ.setdefault("RSK_CACHE_DIR", str(ROOT / ".rsk-cache"))


def frame_image(i: int, size: tuple[int, int] = (64, 48)) -> np.ndarray:
    """An RGB frame that differs from its neighbours: a bright square moving over a tinted field."""
    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (40 + (i * 7) % 150, 60, 90)
    x = (i * 3) % max(1, w - 12)
    img[h // 3 : h // 3 + 12, x : x + 12] = (250, 250, 40)
    return img


def write_video(path: Path, n: int, size: tuple[int, int] = (64, 48), fps: float = 30.0) -> Path:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    assert writer.isOpened()
    for i in range(n):
        writer.write(cv2.cvtColor(frame_image(i, size), cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def write_gif(path: Path, n: int, size: tuple[int, int] = (64, 48)) -> Path:
    import cv2

    anim = cv2.Animation()
    anim.frames = [cv2.cvtColor(frame_image(i, size), cv2.COLOR_RGB2BGR) for i in range(n)]
    anim.durations = [33] * n
    assert cv2.imwriteanimation(str(path), anim)
    return path


def write_rgbd_folder(video: Path, n: int) -> Path:
    """The RS-RGBD layout: <video>/<video>/<i>_rgb.png (+ depth) beside <video>/semantics/."""
    import cv2

    frames = video / video.name
    frames.mkdir(parents=True)
    (video / "semantics").mkdir()
    for i in range(n):
        cv2.imwrite(str(frames / f"{i}_rgb.png"), cv2.cvtColor(frame_image(i), cv2.COLOR_RGB2BGR))
        np.save(frames / f"{i}_depth.npy", np.zeros((2, 2), np.uint16))
    return video


def tiny_model(clip_len: int = 30, seed: int = 0, attention: bool = True, backbone: str = "efficientnet-lite0",
               frame_stride: int = 1):
    """A random seq2seq captioner built from the model developer's config, small enough to be instant."""
    import torch

    from rsk.captioner.config import ModelConfig, TrainConfig
    from rsk.captioner.model import CaptionModel, Seq2Seq
    from rsk.captioner.vocab import Vocabulary

    torch.manual_seed(seed)
    vocab = Vocabulary.build(["wam grasp glass_cup", "human pour cold_water from glass_cup to centric_bowl"])
    cfg = ModelConfig(hidden=16, embed=16, attn_dim=16, attention=attention, vocab_size=len(vocab))
    return CaptionModel(Seq2Seq(cfg), vocab, cfg, TrainConfig(clip_len=clip_len, frame_stride=frame_stride),
                        {"name": backbone, "feature_shape": [1280, 7, 7]})


def sentence_checkpoint(path: Path, sentence: str = "wam grasp glass_cup", clip_len: int = 30, steps: int = 150) -> Path:
    """A real checkpoint file of a tiny captioner taught to say `sentence` whatever it sees.

    Teacher-forced Adam steps on varied random feature clips until greedy decoding gives the
    sentence: a model whose output a CLI test can predict, trained in about a second.
    """
    import torch

    from rsk.captioner.config import TrainConfig
    from rsk.captioner.model import checkpoint_dict, save_checkpoint
    from rsk.captioner.vocab import BOS_ID

    model = tiny_model(clip_len=clip_len, attention=False)
    net, vocab = model.net, model.vocab
    target = torch.tensor([vocab.encode(sentence)])  # (1, K)
    words_in = torch.cat([torch.full((1, 1), BOS_ID), target[:, :-1]], dim=1)
    gen = torch.Generator().manual_seed(0)
    opt = torch.optim.Adam(net.parameters(), lr=3e-2)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    net.train()
    for step in range(steps):
        # (4, 6, 1280, 1, 1), each clip at its own scale; a mean-pooled model: 1 x 1 maps teach the same
        feats = torch.rand(4, 6, 1280, 1, 1, generator=gen) * (1 + 5 * torch.rand(4, 1, 1, 1, 1, generator=gen))
        logits, _ = net(feats, words_in.expand(4, -1))
        loss = torch.nn.functional.cross_entropy(logits.reshape(-1, logits.size(-1)), target.expand(4, -1).reshape(-1))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if loss.item() < 1e-3:
            break
    net.eval()
    torch.set_num_threads(threads)
    ckpt = checkpoint_dict(net, vocab, TrainConfig(clip_len=clip_len),
                           {"name": "efficientnet-lite0", "feature_shape": [1280, 7, 7]})
    save_checkpoint(path, ckpt)
    return path
