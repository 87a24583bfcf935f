"""Training end to end on a tiny feature store: features once per frame, model selection, resume."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rsk.captioner.config import ModelConfig, TrainConfig, load_preset, variant_config
from rsk.captioner.features import FeatureStore, VideoFrames
from rsk.captioner.model import load_checkpoint
from rsk.captioner.train import ClipRecord, split_videos, train
from rsk.errors import CheckpointError, DatasetError, UsageError

CAPTIONS = {(255, 0, 0): "wam grasp glass_cup", (0, 255, 0): "human pour cold_water from glass_cup to centric_bowl",
            (0, 0, 255): "wam release glass_cup"}


def colour_video(colours, n_per: int = 8) -> np.ndarray:
    """Frames of 12x12 pixels: a coloured square in a corner per segment, moving by one pixel a frame."""
    frames = []
    for i, c in enumerate(colours):
        for k in range(n_per):
            img = np.zeros((12, 12, 3), np.uint8)
            y, x = (i % 2) * 6, (k % 3)
            img[y : y + 6, x : x + 6] = c
            frames.append(img)
    return np.stack(frames)


def pool3(images: np.ndarray) -> np.ndarray:
    """A cheap real 'backbone': 4x4 average pooling -> (n, 3, 3, 3) in [0, 1]."""
    n = len(images)
    return images.reshape(n, 3, 4, 3, 4, 3).mean(axis=(2, 4)).transpose(0, 3, 1, 2) / 255.0


@pytest.fixture
def dataset(tmp_path):
    colours = list(CAPTIONS)
    videos, clips, calls = [], [], []
    for v in range(4):
        order = colours[v % 3:] + colours[: v % 3]
        frames = colour_video(order)
        key = f"task/v{v}"
        videos.append(VideoFrames(key, len(frames), lambda idx, f=frames: calls.append(list(idx)) or f[list(idx)]))
        for seg, c in enumerate(order):
            for start in (seg * 8, seg * 8 + 2, seg * 8 + 4):
                clips.append(ClipRecord(key, start, start + 3, CAPTIONS[c]))
    store = FeatureStore.build(videos, pool3, "pool3", tmp_path / "features", batch=5)
    return store, clips, calls, videos


def test_features_computed_once_per_frame_and_reused(dataset, tmp_path):
    store, _, calls, videos = dataset
    frames = [i for idx in calls for i in idx]
    assert len(frames) == sum(v.n_frames for v in videos)  # every frame once, in batches
    assert store.shape == (3, 3, 3) and store.clip("task/v1", 2, 5).shape == (4, 3, 3, 3)
    assert store.clip("task/v0", 0, 3).dtype == np.float16
    before = len(calls)
    again = FeatureStore.build(videos, pool3, "pool3", tmp_path / "features")
    assert len(calls) == before  # a complete store is reused, nothing recomputed
    assert again.keys == store.keys
    with pytest.raises(DatasetError, match="backbone"):
        FeatureStore.build(videos, pool3, "other", tmp_path / "features")


def test_features_of_every_kth_frame(dataset, tmp_path):
    store, _, _, videos = dataset
    sparse = FeatureStore.build(videos, pool3, "pool3", tmp_path / "sparse", frame_step=2)
    assert sparse.video("task/v0").shape[0] == 12
    assert np.array_equal(sparse.clip("task/v0", 4, 11, stride=2), store.clip("task/v0", 4, 11, stride=2))
    with pytest.raises(DatasetError, match="multiples of 2"):
        sparse.clip("task/v0", 3, 10, stride=2)


def test_split_holds_out_whole_videos():
    train_keys, val_keys = split_videos([f"v{i}" for i in range(10)] * 3, 0.2, seed=1)
    assert len(val_keys) == 2 and not set(train_keys) & set(val_keys)
    assert split_videos(["a", "b"], 0.5, 1) == split_videos(["b", "a"], 0.5, 1)


@pytest.mark.slow
def test_train_learns_selects_and_resumes(dataset, tmp_path):
    store, clips, _, _ = dataset
    model_cfg = dataclasses.replace(variant_config("seq2seq-concat-att", ModelConfig()), hidden=32, embed=16,
                                    attn_dim=16, feature_proj=0, max_len=10)
    cfg = TrainConfig(lr=1e-2, batch_size=8, epochs=25, patience=0, val_fraction=0.25, clip_len=4,
                      backbone="pool3", threads=1)
    out = tmp_path / "model"
    result = train(store, clips, model_cfg, cfg, out)
    assert result.epochs_run == 25 and result.val_clips == 9 and result.train_clips == 27
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"] / 5
    model = load_checkpoint(result.best)
    assert model.info["val_videos"] == result.val_videos and model.backbone["name"] == "pool3"
    assert model.info["best_epoch"] == result.best_epoch
    held_out = [c for c in clips if c.video in result.val_videos]
    feats = np.stack([store.clip(c.video, c.start, c.end) for c in held_out])
    predicted = [c.text for c in model.caption_batch(feats, [(c.start, c.end) for c in held_out])]
    assert predicted == [c.caption for c in held_out]
    with pytest.raises(UsageError, match="--resume"):
        train(store, clips, model_cfg, cfg, out)
    more = train(store, clips, model_cfg, dataclasses.replace(cfg, epochs=27), out, resume=True)
    assert more.epochs_run == 27 and [h["epoch"] for h in more.history] == list(range(1, 28))
    with pytest.raises(UsageError, match="other settings"):
        train(store, clips, model_cfg, dataclasses.replace(cfg, lr=0.5, epochs=30), out, resume=True)
    with pytest.raises(CheckpointError, match="nothing to resume"):
        train(store, clips, model_cfg, cfg, tmp_path / "empty", resume=True)


def test_pca_projection_path(dataset, tmp_path):
    store, clips, _, _ = dataset
    model_cfg, cfg = load_preset("tiny")
    model_cfg = dataclasses.replace(model_cfg, feature_proj=2)
    cfg = dataclasses.replace(cfg, clip_len=4, epochs=1, backbone="pool3")
    result = train(store, clips, model_cfg, cfg, tmp_path / "m")
    model = load_checkpoint(result.best)
    assert model.net.proj.weight.shape == (2, 3)
    assert model.caption(store.clip("task/v0", 0, 3), 0, 3).attention.shape == (4, 3, 3)


def test_clip_of_wrong_length_is_a_dataset_error(dataset, tmp_path):
    store, clips, _, _ = dataset
    bad = clips + [ClipRecord("task/v0", 0, 9, "wam grasp glass_cup")]
    with pytest.raises(DatasetError, match="not 4 frames"):
        train(store, bad, ModelConfig(hidden=8, embed=8, attn_dim=8), TrainConfig(clip_len=4), tmp_path / "x")


def test_extra_options_fixed_validation_videos_and_regularisers(dataset, tmp_path):
    store, clips, _, _ = dataset
    model_cfg, cfg = load_preset("tiny")
    model_cfg = dataclasses.replace(model_cfg, feature_proj=2)
    extra = {"val_videos": ["task/v3"], "weight_decay": 1e-4, "label_smoothing": 0.1, "feature_dropout": 0.2,
             "pca_whiten": False}
    cfg = dataclasses.replace(cfg, clip_len=4, epochs=1, backbone="pool3", extra=extra)
    result = train(store, clips, model_cfg, cfg, tmp_path / "m")
    assert result.val_videos == ["task/v3"]
    info = load_checkpoint(result.best).info
    assert info["val_videos"] == ["task/v3"] and "task/v3" not in info["train_videos"]
    bad = dataclasses.replace(cfg, extra={"val_videos": ["task/nope"]})
    with pytest.raises(DatasetError, match="task/nope"):
        train(store, clips, model_cfg, bad, tmp_path / "bad")


def _with_grey_patch(frames: np.ndarray) -> np.ndarray:
    """colour_video's frames with a static grey patch in the corner opposite each segment's square:
    something to look at that says nothing about the caption."""
    out = frames.copy()
    for k in range(len(out)):
        top = (k // 8) % 2 == 0  # segment i draws its square at y = (i % 2) * 6
        out[k, 8:12, 8:12] = 128 if top else 0
        if not top:
            out[k, 0:4, 8:12] = 128
    return out


def _patch_box(clip: ClipRecord) -> ClipRecord:
    top = (clip.start // 8) % 2 == 0
    return dataclasses.replace(clip, box=(8.0, 8.0, 12.0, 12.0) if top else (8.0, 0.0, 12.0, 4.0), frame_size=(12, 12))


def test_attention_supervision_moves_attention_onto_the_boxes(tmp_path):
    videos, clips = [], []
    for v in range(4):
        order = list(CAPTIONS)[v % 3:] + list(CAPTIONS)[: v % 3]
        frames = _with_grey_patch(colour_video(order))
        videos.append(VideoFrames(f"task/v{v}", len(frames), lambda idx, f=frames: f[list(idx)]))
        clips += [_patch_box(ClipRecord(f"task/v{v}", s, s + 3, CAPTIONS[c]))
                  for seg, c in enumerate(order) for s in (seg * 8, seg * 8 + 2, seg * 8 + 4)]
    store = FeatureStore.build(videos, pool3, "pool3", tmp_path / "features", batch=5)
    model_cfg = dataclasses.replace(variant_config("seq2seq-concat-att", ModelConfig()), hidden=32, embed=16,
                                    attn_dim=16, feature_proj=0, max_len=10)
    cfg = TrainConfig(lr=1e-2, batch_size=8, epochs=25, patience=0, val_fraction=0.25, clip_len=4,
                      backbone="pool3", threads=1, extra={"val_videos": ["task/v3"]})
    plain = train(store, clips, model_cfg, cfg, tmp_path / "plain")
    taught = train(store, clips, model_cfg, dataclasses.replace(cfg, extra={**cfg.extra, "attention_supervision": 1.0}),
                   tmp_path / "taught")
    # On the held-out video, the taught attention sits on the patch from the first epochs on; left to
    # the captions alone it wanders (here the box is not where the caption's evidence is, so the
    # taught model's captions lag: this checks where attention goes, not that boxes help captions).
    def mean_pointing(result):
        return float(np.mean([h["val_pointing"] for h in result.history]))

    assert mean_pointing(taught) >= 0.95 and mean_pointing(taught) - mean_pointing(plain) >= 0.15
    assert taught.history[-1]["train_loss"] < taught.history[0]["train_loss"] / 4
    unboxed = [dataclasses.replace(c, box=None, frame_size=None) for c in clips]
    with pytest.raises(DatasetError, match="no training clip has a target box"):
        train(store, unboxed, model_cfg, dataclasses.replace(cfg, extra={"attention_supervision": 1.0}), tmp_path / "x")
    no_att = variant_config("seq2seq-concat", model_cfg)  # nothing to supervise: trained as it is
    same = dataclasses.replace(cfg, epochs=2)
    with_extra = train(store, clips, no_att, dataclasses.replace(same, extra={**same.extra, "attention_supervision": 1.0}),
                       tmp_path / "y")
    without = train(store, clips, no_att, same, tmp_path / "z")
    assert [h["train_loss"] for h in with_extra.history] == [h["train_loss"] for h in without.history]


def test_attention_box_loss_and_masks():
    import torch

    from rsk.captioner.train import _Batches, attention_box_loss

    att = torch.zeros(1, 2, 3, 3)
    att[0, :, 0, 2] = 0.5  # half the mass on the top-right cell, at both steps
    att[0, :, 2, 0] = 0.5
    mask = torch.zeros(1, 3, 3)
    mask[0, 0, 2] = 1.0
    assert float(attention_box_loss(att, mask, torch.tensor([True]))) == pytest.approx(-np.log(0.5))
    assert float(attention_box_loss(att, mask, torch.tensor([False]))) == 0.0
    data = _Batches.__new__(_Batches)
    data.clips = [ClipRecord("v", 0, 3, "x", box=(90.0, 10.0, 150.0, 20.0), frame_size=(120, 160)),
                  ClipRecord("v", 0, 3, "x")]
    masks, valid = data.box_masks([0, 1], 3, 4)  # cells of 40 x 40 pixels
    assert valid.tolist() == [True, False]
    assert masks[0].nonzero().tolist() == [[0, 2], [0, 3]]


def test_slow_motion_rows_end_on_the_same_frame(dataset):
    import random

    import torch

    from rsk.captioner.train import _Batches
    from rsk.captioner.vocab import Vocabulary

    store, clips, _, _ = dataset
    model_cfg = ModelConfig(hidden=8, embed=8, attn_dim=8, max_len=10)
    cfg = TrainConfig(clip_len=4, backbone="pool3", extra={"slow_motion": 3.0})
    vocab = Vocabulary.build(c.caption for c in clips)
    data = _Batches(store, clips, vocab, model_cfg, cfg, None)
    i = next(n for n, c in enumerate(clips) if (c.video, c.start) == ("task/v1", 2))
    assert data.frame_rows(i) == [2, 3, 4, 5]
    assert data.frame_rows(i, 2.0) == [3, 4, 4, 5]  # played twice as slowly, ending on frame 5
    assert data.frame_rows(i, 3.0) == [4, 4, 5, 5]
    idx = list(range(len(clips)))
    plain, words, target = data.batch(idx)  # validation batches: no rng, never slowed
    assert torch.equal(plain, torch.from_numpy(np.stack([store.clip(c.video, c.start, c.end) for c in clips])).float())
    feats, words2, target2 = data.batch(idx, random.Random(7))
    assert torch.equal(words, words2) and torch.equal(target, target2)  # the caption of the last frame holds
    rng = random.Random(7)
    slows = [rng.uniform(1.0, 3.0) if rng.random() < 0.5 else 1.0 for _ in idx]
    expected = np.stack([store.video(c.video)[data.frame_rows(n, f)] for n, (c, f) in enumerate(zip(clips, slows))])
    assert torch.equal(feats, torch.from_numpy(expected).float())
    changed = sum(not torch.equal(a, b) for a, b in zip(feats, plain))
    assert 0 < changed < len(clips)  # about half the clips are slowed, each by its own factor


def test_slow_motion_training_is_deterministic_and_checked(dataset, tmp_path):
    store, clips, _, _ = dataset
    model_cfg, cfg = load_preset("tiny")
    model_cfg = dataclasses.replace(model_cfg, feature_proj=0)  # raw features: the store path of batch()
    cfg = dataclasses.replace(cfg, clip_len=4, frame_stride=1, epochs=2, backbone="pool3", extra={"val_videos": ["task/v3"]})
    slowed = dataclasses.replace(cfg, extra={**cfg.extra, "slow_motion": 2.5})
    a = train(store, clips, model_cfg, slowed, tmp_path / "a")
    b = train(store, clips, model_cfg, slowed, tmp_path / "b")
    plain = train(store, clips, model_cfg, cfg, tmp_path / "c")
    import torch

    weights = [torch.load(r.last, weights_only=True)["state_dict"] for r in (a, b, plain)]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])  # the draws are seeded
    assert not all(torch.equal(weights[0][k], weights[2][k]) for k in weights[0])  # and they change training
    assert load_checkpoint(a.best).train_config.extra["slow_motion"] == 2.5
    with pytest.raises(UsageError, match="slow_motion"):
        train(store, clips, model_cfg, dataclasses.replace(cfg, extra={"slow_motion": 0.5}), tmp_path / "d")


def test_shipped_presets_differ_only_in_what_needs_synthetic_data():
    model_cfg, cfg = load_preset("shipped")
    synth_model, synth = load_preset("shipped-synth")
    assert synth_model == model_cfg
    extra = dict(synth.extra)
    assert len(extra.pop("val_videos")) == 42 and extra.pop("attention_supervision") == 0.3  # boxes: synthetic only
    assert dataclasses.replace(synth, extra=extra) == cfg and cfg.extra == {"slow_motion": 2.5}
