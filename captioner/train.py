"""Training the captioner on offline features: masked loss, Adam, model selection on held-out TRAINING videos.

    result = train(store, clips, model_cfg, train_cfg, Path("build/model"))   # -> best.pt, last.pt
    result = train(store, clips, model_cfg, train_cfg, Path("build/model"), resume=True)

`best.pt` (fp16 weights, the form that ships) is the epoch with the lowest loss on the validation
videos, a part of the training data; evaluation splits are never seen here. `last.pt` also holds the
optimizer, so a killed run resumes where it stopped.
"""
from __future__ import annotations

import dataclasses
import math
import random
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from rsk.captioner.config import ModelConfig, TrainConfig, check_extra
from rsk.captioner.distributed import World, autocast
from rsk.captioner.familiarity import validation_statistics
from rsk.captioner.features import FeatureStore, parent_key
from rsk.captioner.model import Seq2Seq, checkpoint_dict, read_checkpoint, save_checkpoint
from rsk.captioner.vocab import BOS_ID, PAD_ID, Vocabulary
from rsk.errors import CheckpointError, DatasetError, UsageError

BEST, LAST = "best.pt", "last.pt"


@dataclass(frozen=True)
class ClipRecord:
    """One labelled clip: frames start..end (inclusive) of a video in the feature store."""

    video: str
    start: int
    end: int
    caption: str
    split: str = "train"
    # the union of the action target's boxes (x0, y0, x1, y1, pixels) over the frames the model sees,
    # and the frame's (height, width): only for attention supervision (extra.attention_supervision)
    box: tuple[float, float, float, float] | None = None
    frame_size: tuple[int, int] | None = None


@dataclass
class TrainResult:
    best: Path
    last: Path
    epochs_run: int
    best_epoch: int
    best_val_loss: float
    train_clips: int
    val_clips: int
    val_videos: list[str]
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0


def split_videos(keys: list[str], val_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """Hold out whole videos (overlapping clips of one video would leak into validation otherwise)."""
    keys = sorted(set(keys))
    if val_fraction <= 0 or len(keys) < 2:
        return keys, []
    rng = random.Random(seed)
    shuffled = keys[:]
    rng.shuffle(shuffled)
    n_val = min(len(keys) - 1, max(1, round(len(keys) * val_fraction)))
    return sorted(shuffled[n_val:]), sorted(shuffled[:n_val])


def hold_out(keys: list[str], cfg: TrainConfig) -> tuple[list[str], list[str]]:
    """(training, validation) video keys: extra.val_videos when given, else split_videos."""
    fixed_val = cfg.extra.get("val_videos")  # an explicit list of held-out videos (comparable runs)
    if not fixed_val:
        return split_videos(keys, cfg.val_fraction, cfg.seed)
    missing = sorted(set(fixed_val) - set(keys))
    if missing:
        raise DatasetError(f"validation video {missing[0]!r} (train extra.val_videos) is not a training video "
                           "of this dataset; fix the preset")
    return sorted(set(keys) - set(fixed_val)), sorted(set(fixed_val))


def pca_projection(store: FeatureStore, videos: list[str], dim: int, seed: int, samples: int = 20000,
                   whiten: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """A PCA of the backbone channels over the training frames -> (weight (D, C), bias (D,)); whitened (unit
    variance per component) or, with whiten=False, one common scale (unit mean variance: the leading
    components keep their larger share)."""
    rng = np.random.default_rng(seed)
    c = store.shape[0]
    per_video = max(1, samples // max(1, len(videos)))
    rows = []
    for key in videos:
        frames = store.video(key)  # (N, C, H, W)
        idx = np.sort(rng.choice(len(frames), size=min(len(frames), max(1, per_video // (store.shape[1] * store.shape[2]) + 1)), replace=False))
        rows.append(np.asarray(frames[idx], np.float32).transpose(0, 2, 3, 1).reshape(-1, c))  # (n*H*W, C)
    x = torch.from_numpy(np.concatenate(rows))
    mean = x.mean(0)
    cov = torch.cov((x - mean).T)  # (C, C)
    try:
        evals, evecs = torch.linalg.eigh(cov)  # ascending
    except torch.linalg.LinAlgError:  # a few near-identical frames (a tiny dataset): LAPACK needs a ridge
        ridge = 1e-6 * max(float(cov.diagonal().mean()), 1e-12)
        evals, evecs = torch.linalg.eigh(cov + ridge * torch.eye(c))
    evals, evecs = evals.flip(0)[:dim], evecs.flip(1)[:, :dim]  # (D,), (C, D)
    if whiten:
        weight = (evecs / torch.sqrt(evals.clamp_min(1e-6))).T  # (D, C), unit variance per component
    else:
        weight = (evecs / torch.sqrt(evals.clamp_min(1e-6).mean())).T  # (D, C), unit variance on average
    return weight.contiguous(), -(weight @ mean)


class _Batches:
    """Clips as padded tensors; features either from the store or from a precomputed projection."""

    def __init__(self, store: FeatureStore, clips: list[ClipRecord], vocab: Vocabulary, cfg: ModelConfig,
                 tcfg: TrainConfig, projected: dict[str, torch.Tensor] | None):
        self.store, self.clips, self.vocab, self.cfg, self.tcfg = store, clips, vocab, cfg, tcfg
        self.projected = projected
        self.targets = [vocab.encode(c.caption, cfg.max_len) for c in clips]

    def __len__(self) -> int:
        return len(self.clips)

    def box_masks(self, idx: list[int], h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, h, w) masks of the feature-map cells each clip's target box touches, and (B,) which
        clips have a box. The backbone resizes whole frames, so cell (i, j) covers the frame's
        [j W/w, (j+1) W/w] x [i H/h, (i+1) H/h]."""
        masks = torch.zeros(len(idx), h, w)
        valid = torch.zeros(len(idx), dtype=torch.bool)
        for row, i in enumerate(idx):
            clip = self.clips[i]
            if clip.box is None or clip.frame_size is None:
                continue
            height, width = clip.frame_size
            x0, y0, x1, y1 = clip.box
            j0, j1 = int(max(0, x0) * w // width), int(min(width - 1e-6, x1) * w // width)
            i0, i1 = int(max(0, y0) * h // height), int(min(height - 1e-6, y1) * h // height)
            if j1 < j0 or i1 < i0:
                continue
            masks[row, i0 : i1 + 1, j0 : j1 + 1] = 1.0
            valid[row] = True
        return masks, valid

    def frame_rows(self, i: int, slow: float = 1.0) -> list[int]:
        """Rows of the feature store (frames 0, k, 2k, ...) the model sees for clip i. slow > 1 plays
        the clip that many times slower, ending on the same frame (so its label, the segment of the
        last frame, holds): frame j of T is the stored frame nearest to last - (T-1-j) * stride / slow,
        so frames repeat as in a slowed-down or paused video."""
        k, m = self.store.frame_step, self.tcfg.frame_stride // self.store.frame_step
        clip = self.clips[i]
        first, count = clip.start // k, len(range(clip.start // k, clip.end // k + 1, m))
        last = first + (count - 1) * m
        if slow <= 1.0:
            return list(range(first, last + 1, m))
        return [last - int((count - 1 - j) * m / slow + 0.5) for j in range(count)]

    def tokens(self, idx: list[int]) -> int:
        """Target tokens (words + EOS) of clips idx: what the masked loss of a batch is averaged over."""
        return sum(len(self.targets[i]) for i in idx)

    def batch(self, idx: list[int], rng: random.Random | None = None, keep: list[int] | None = None
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Features, input words and targets of clips idx. With rng and extra.slow_motion = F, each clip
        is played f times slower with probability 1/2, f uniform in [1, F] (training only). `keep`:
        positions in idx to return (a process's share of a global batch; the draws are those of all idx)."""
        s = self.tcfg.frame_stride
        slow_max = float(self.tcfg.extra.get("slow_motion", 1.0)) if rng is not None else 1.0
        slows = [rng.uniform(1.0, slow_max) if slow_max > 1.0 and rng.random() < 0.5 else 1.0 for _ in idx]
        if keep is not None:
            idx, slows = [idx[j] for j in keep], [slows[j] for j in keep]
        if self.projected is not None:
            feats = torch.stack([self.projected[self.clips[i].video][self.frame_rows(i, f)] for i, f in zip(idx, slows)])
        elif slow_max > 1.0:
            feats = torch.from_numpy(np.stack([self.store.video(self.clips[i].video)[self.frame_rows(i, f)]
                                               for i, f in zip(idx, slows)]))
        else:
            feats = torch.from_numpy(np.stack([self.store.clip(self.clips[i].video, self.clips[i].start, self.clips[i].end, s) for i in idx]))
        feats = feats.float()  # (B, T, C, H, W)
        k = max(len(self.targets[i]) for i in idx)
        target = torch.full((len(idx), k), PAD_ID, dtype=torch.long)  # (B, K): words + EOS, then PAD
        for row, i in enumerate(idx):
            target[row, : len(self.targets[i])] = torch.tensor(self.targets[i])
        words_in = torch.cat([torch.full((len(idx), 1), BOS_ID, dtype=torch.long), target[:, :-1]], dim=1)  # (B, K)
        return feats, words_in, target


def attention_box_loss(attention: torch.Tensor, masks: torch.Tensor, valid: torch.Tensor,
                       count: int | None = None) -> torch.Tensor:
    """-log of the time-averaged attention mass on the target box's cells, averaged over the clips that
    have a box (or summed and divided by `count`, the boxed clips of the whole global batch).
    attention (B, T, h, w) sums to 1 over (h, w) at each step; masks (B, h, w); valid (B,)."""
    if not bool(valid.any()):
        return attention.sum() * 0.0
    mass = (attention.float().mean(dim=1) * masks).sum(dim=(1, 2))  # (B,)
    loss = -torch.log(mass[valid].clamp_min(1e-6))
    return loss.mean() if count is None else loss.sum() / count


def _check_clips(store: FeatureStore, clips: list[ClipRecord], length: int) -> None:
    for c in clips:
        if c.video not in store.index["videos"]:
            raise DatasetError(f"clip of video {c.video!r} has no features in {store.root}; recompute the features")
        if c.end - c.start + 1 != length:
            raise DatasetError(f"clip {c.video}:{c.start}-{c.end} is not {length} frames long (--clip-len)")
        if c.end >= store.index["videos"][c.video]["frames"]:
            raise DatasetError(f"clip {c.video}:{c.start}-{c.end} runs past the video's {store.index['videos'][c.video]['frames']} frames")


def _evaluate_loss(net: Seq2Seq, data: _Batches, batch_size: int, world: World | None = None
                   ) -> tuple[float, float, float | None]:
    """Mean token loss, exact-caption accuracy (teacher forced, argmax) and, for clips with a target
    box and a model with attention, the pointing game (as `rsk evaluate` plays it) on a set of clips.
    Under torchrun each process scores its share of the clips and the sums are added up."""
    from rsk.captioner.evaluate import attention_peak, point_hits

    world = world or World(device=torch.device("cpu"))
    net.eval()
    total, tokens, exact, hits, boxed = 0.0, 0, 0, 0, 0
    mine = world.share(range(len(data)))
    with torch.inference_mode(), autocast(world.device):
        for b in range(0, len(mine), batch_size):
            idx = mine[b : b + batch_size]
            feats, words_in, target = (t.to(world.device) for t in data.batch(idx))
            logits, attention = net(feats, words_in)  # (B, K, V), (B, T, h, w) or None
            logits = logits.float()
            mask = target != PAD_ID
            total += float(nn.functional.cross_entropy(logits[mask], target[mask], reduction="sum"))
            tokens += int(mask.sum())
            exact += int(((logits.argmax(-1) == target) | ~mask).all(dim=1).sum())
            if attention is None:
                continue
            for row, i in enumerate(idx):
                clip = data.clips[i]
                if clip.box is not None and clip.frame_size is not None:
                    boxed += 1
                    hits += point_hits(attention_peak(attention[row].float().cpu().numpy(), clip.frame_size), clip.box)
    total, tokens, exact, hits, boxed = world.sum([total, tokens, exact, hits, boxed])
    return total / max(1, tokens), exact / max(1, len(data)), (hits / boxed if boxed else None)


def train(store: FeatureStore, clips: list[ClipRecord], model_cfg: ModelConfig, train_cfg: TrainConfig,
          out_dir: Path, resume: bool = False, progress: bool = False, world: World | None = None) -> TrainResult:
    """Train one model; writes out_dir/best.pt and out_dir/last.pt after every epoch, and at the end
    best.onnx.zip, the ONNX form of best.pt (rsk.captioner.runtime), so inference needs no torch.

    `world` places the run: its device (the CPU by default) and, under torchrun, this process's rank;
    only rank 0 writes files and shows progress, and every process trains the same model.
    """
    started = time.perf_counter()
    world = world or World(device=torch.device("cpu"))
    device = world.device
    progress = progress and world.primary
    out_dir = Path(out_dir)
    best_path, last_path = out_dir / BEST, out_dir / LAST
    if not resume and (best_path.exists() or last_path.exists()):
        raise UsageError(f"{out_dir} already holds a checkpoint; pass --resume to continue it or choose another --out")
    if resume and not last_path.exists():
        raise CheckpointError(f"{last_path}: nothing to resume (train without --resume first)")
    check_extra(train_cfg.extra, "train config")
    if float(train_cfg.extra.get("slow_motion", 1.0)) < 1.0:
        raise UsageError(f"train extra.slow_motion = {train_cfg.extra['slow_motion']}: the largest slow-down factor "
                         "must be >= 1 (1 = off), e.g. 2.5")
    train_clips_all = [c for c in clips if c.split == "train"]
    if not train_clips_all:
        raise DatasetError("no training clips (every clip belongs to an evaluation split)")
    _check_clips(store, train_clips_all, train_cfg.clip_len)
    if train_cfg.frame_stride % store.frame_step or any(c.start % store.frame_step for c in train_clips_all):
        raise DatasetError(f"{store.root} holds every {store.frame_step}th frame; --frame-stride and every clip "
                           f"start must be multiples of it (recompute the features)")
    torch.set_num_threads(max(1, train_cfg.threads))
    torch.manual_seed(train_cfg.seed)

    # Videos are held out whole, a recoloured copy (extra.recolour_share) with the video it was made
    # from: copies of training videos train, copies of validation videos are not used at all.
    train_keys, val_keys = hold_out(sorted({parent_key(c.video) for c in train_clips_all}), train_cfg)
    fit, held = set(train_keys), set(val_keys)
    tr = [c for c in train_clips_all if parent_key(c.video) in fit]
    va = [c for c in train_clips_all if c.video in held]

    state = read_checkpoint(last_path) if resume else None
    if state is not None:
        vocab = Vocabulary(state["vocab"])
        model_cfg = ModelConfig(**state["model_config"])
        saved = TrainConfig(**state["train_config"])
        if dataclasses.replace(saved, epochs=train_cfg.epochs, patience=train_cfg.patience, threads=train_cfg.threads) != train_cfg:
            raise UsageError(f"{last_path}: trained with other settings than asked now; resume with the same preset and options")
    else:
        vocab = Vocabulary.build(c.caption for c in tr)
        model_cfg = dataclasses.replace(model_cfg, vocab_size=len(vocab), feature_dim=store.shape[0])
    net = Seq2Seq(model_cfg)  # the same initial weights in every process (same seed)
    frozen_proj = model_cfg.feature_proj > 0 and bool(train_cfg.extra.get("pca_projection", True))
    if state is not None:
        net.load_state_dict(state["state_dict"])
    elif frozen_proj:
        weight, bias = pca_projection(store, train_keys, model_cfg.feature_proj, train_cfg.seed,
                                      whiten=bool(train_cfg.extra.get("pca_whiten", True)))
        net.proj.weight.data.copy_(weight)
        net.proj.bias.data.copy_(bias)
    projected = None
    if frozen_proj:
        # A frozen 1x1 projection can be applied to every frame once instead of in every step.
        net.proj.requires_grad_(False)
        projected = {}
        with torch.inference_mode():
            for key in sorted({c.video for c in tr} | {c.video for c in va}):
                frames = torch.from_numpy(np.asarray(store.video(key), np.float32))  # (N, C, H, W)
                projected[key] = (torch.einsum("nchw,dc->ndhw", frames, net.proj.weight) + net.proj.bias[:, None, None]).half()
        net_forward_proj = net.proj
        net.proj = None  # the batches already hold projected features
    net.to(device)
    model = net
    if world.size > 1:  # gradients averaged over the processes after every backward
        from torch.nn.parallel import DistributedDataParallel

        model = DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
    # Regularisers without a field of their own live in TrainConfig.extra (kept in the checkpoint):
    # weight_decay (Adam's L2), label_smoothing (of the masked loss), feature_dropout (dropout on the
    # input features of every training clip, before attention; the model itself is unchanged).
    extra = train_cfg.extra
    optimizer = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=train_cfg.lr,
                                 weight_decay=float(extra.get("weight_decay", 0.0)))
    if state is not None:
        optimizer.load_state_dict(state["optimizer"])
    info = dict(state["info"]) if state is not None else {}
    history: list[dict] = list(info.get("history", []))
    best_val = info.get("best_val_loss", math.inf)
    best_epoch = info.get("best_epoch", 0)
    start_epoch = info.get("epoch", 0) + 1
    backbone = {"name": store.backbone, "feature_shape": list(store.shape)}

    data_tr = _Batches(store, tr, vocab, model_cfg, train_cfg, projected)
    data_va = _Batches(store, va, vocab, model_cfg, train_cfg, projected)
    # How training-like a clip looks (captioner.familiarity): the validation clips' whitened energy.
    familiar = None
    if frozen_proj and va:
        familiar = validation_statistics([float(projected[c.video][data_va.frame_rows(i)].float().pow(2).mean())
                                          for i, c in enumerate(va)], net_forward_proj.weight.detach().numpy(),
                                         net_forward_proj.bias.detach().numpy())
    # The masked loss: PAD positions count for nothing. One process averages over its batch's tokens as
    # it always has (bit for bit the same models); several sum their part and divide by the global
    # batch's tokens, the same average in another order of additions.
    loss_fn = nn.CrossEntropyLoss(ignore_index=PAD_ID, reduction="mean" if world.size == 1 else "sum",
                                  label_smoothing=float(extra.get("label_smoothing", 0.0)))
    feature_dropout = float(extra.get("feature_dropout", 0.0))
    # attention_supervision: weight of -log(attention mass on the target's box), from the generator's
    # boxes of the training videos (ClipRecord.box); 0 trains attention from the captions alone (the paper)
    # (a variant without attention has nothing to supervise: --all-variants trains it as it is)
    att_weight = float(extra.get("attention_supervision", 0.0)) if model_cfg.attention else 0.0
    if att_weight and not any(c.box is not None for c in tr):
        raise DatasetError("extra.attention_supervision is set, but no training clip has a target box "
                           "(boxes.jsonl of rsk synth); train without it on data that has no boxes")

    def snapshot(epoch: int, fp16: bool, with_optimizer: bool) -> dict:
        if frozen_proj:
            net.proj = net_forward_proj
        meta = {"epoch": epoch, "best_epoch": best_epoch, "best_val_loss": best_val, "history": history,
                "train_videos": train_keys, "val_videos": val_keys, "train_clips": len(tr), "val_clips": len(va)}
        if familiar is not None:
            meta["familiarity"] = familiar
        ckpt = checkpoint_dict(net, vocab, train_cfg, backbone, meta, fp16=fp16,
                               optimizer=optimizer.state_dict() if with_optimizer else None)
        if frozen_proj:
            net.proj = None
        return ckpt

    epoch = start_epoch - 1
    since_best = info.get("since_best", 0)
    for epoch in range(start_epoch, train_cfg.epochs + 1):
        if train_cfg.patience and since_best >= train_cfg.patience:
            epoch -= 1
            break
        net.train()
        epoch_started = time.perf_counter()
        order = list(range(len(data_tr)))
        random.Random(train_cfg.seed * 1000 + epoch).shuffle(order)
        batches = [order[i : i + train_cfg.batch_size] for i in range(0, len(order), train_cfg.batch_size)]
        total, count = 0.0, 0
        bar = tqdm(batches, desc=f"epoch {epoch}/{train_cfg.epochs}", unit="batch", file=sys.stderr,
                   disable=not progress, leave=False)
        augment = random.Random(train_cfg.seed * 1000 + epoch + 500_000)  # slow_motion draws, resumable by epoch
        for idx in bar:
            # This process's share of the global batch; its loss is its part of the global batch's mean,
            # times the world size because DistributedDataParallel averages the gradients of the parts.
            keep, weight = world.share(idx), float(world.size)
            if not keep:  # fewer clips than processes: run one, count nothing, still join the all-reduce
                keep, weight = [0], 0.0
            mine = [idx[j] for j in keep]
            feats, words_in, target = (t.to(device, non_blocking=True) for t in data_tr.batch(idx, augment, keep))
            if feature_dropout:
                feats = nn.functional.dropout(feats, feature_dropout)  # (B, T, C, H, W)
            with autocast(device):
                logits, attention = model(feats, words_in)  # (B, K, V), (B, T, h, w) or None
                loss = loss_fn(logits.float().reshape(-1, logits.size(-1)), target.reshape(-1))
                if world.size > 1:
                    loss = loss / data_tr.tokens(idx)
                if att_weight and attention is not None:
                    masks, valid = (t.to(device) for t in data_tr.box_masks(mine, attention.size(2), attention.size(3)))
                    boxed = int(data_tr.box_masks(idx, 1, 1)[1].sum()) if world.size > 1 else None
                    loss = loss + att_weight * attention_box_loss(attention, masks, valid, count=boxed and max(1, boxed))
                if world.size > 1:
                    loss = loss * weight
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if train_cfg.grad_clip:
                nn.utils.clip_grad_norm_(net.parameters(), train_cfg.grad_clip)
            optimizer.step()
            total += float(loss.detach()) / world.size * len(idx)  # this process's part of the batch mean
            count += len(idx)
            bar.set_postfix(loss=f"{total / count:.3f}")
        total = world.sum([total])[0]
        epoch_seconds = time.perf_counter() - epoch_started  # the training steps, not the validation
        val_loss, val_exact, val_pointing = (_evaluate_loss(net, data_va, 64, world) if va
                                             else (total / count, math.nan, None))
        history.append({"epoch": epoch, "train_loss": round(total / count, 5), "val_loss": round(val_loss, 5),
                        "val_exact": round(val_exact, 4) if va else None,
                        "val_pointing": round(val_pointing, 4) if val_pointing is not None else None,
                        "seconds": round(epoch_seconds, 3)})
        if val_loss < best_val:
            best_val, best_epoch, since_best = val_loss, epoch, 0
            if world.primary:
                save_checkpoint(best_path, snapshot(epoch, fp16=True, with_optimizer=False))
        else:
            since_best += 1
        if world.primary:
            ckpt = snapshot(epoch, fp16=False, with_optimizer=True)
            ckpt["info"]["since_best"] = since_best
            save_checkpoint(last_path, ckpt)
        if progress:
            pointing = f", val pointing {val_pointing:.3f}" if val_pointing is not None else ""
            tqdm.write(f"epoch {epoch}: train loss {total / count:.4f}, val loss {val_loss:.4f}, "
                       f"val exact {val_exact:.3f}{pointing}", file=sys.stderr)
    if world.primary and best_path.is_file():
        from rsk.captioner.export import export_captioner
        from rsk.captioner.model import load_checkpoint
        from rsk.captioner.runtime import export_path

        export_captioner(load_checkpoint(best_path), export_path(best_path))
    return TrainResult(best_path, last_path, epoch, best_epoch, best_val, len(tr), len(va), val_keys, history,
                       time.perf_counter() - started)


def train_dataset(data: Path, out: Path, preset: str | Path = "shipped", variants: list[str] | None = None,
                  all_variants: bool = False, overrides: dict | None = None, features_dir: Path | None = None,
                  resume: bool = False, progress: bool = False, device: str = "auto") -> dict[str, TrainResult]:
    """Train on the training videos of a dataset root; one model in `out`, or each variant in out/<variant>.

    `device`: auto (a GPU when torch sees one, else the CPU), cpu or cuda. Launched by torchrun, the
    processes train one model together (see rsk.captioner.distributed); rank 0 computes missing features.
    """
    from rsk.captioner.config import VARIANTS, load_preset, variant_config
    from rsk.captioner.distributed import select_device, training_world
    from rsk.captioner.features import load_labelled, recoloured

    model_cfg, train_cfg = load_preset(preset)
    overrides = dict(overrides or {})
    if "hidden" in overrides:
        model_cfg = dataclasses.replace(model_cfg, hidden=overrides.pop("hidden"))
    train_cfg = dataclasses.replace(train_cfg, **overrides)
    for name in variants or []:
        variant_config(name)  # UsageError for an unknown name, before any work
    names = list(VARIANTS) if all_variants else list(variants or [])
    step = train_cfg.clip_step or train_cfg.clip_len // 2
    if step % train_cfg.frame_stride:
        raise UsageError(f"clip_step {step} must be a multiple of frame_stride {train_cfg.frame_stride}")
    videos = [v for v in load_labelled(Path(data)) if v.split == "train"]
    if not videos:
        raise DatasetError(f"{data}: no training videos (every video belongs to an evaluation split)")
    # extra.recolour_share: that share of the training videos (never a validation video) gets one copy
    # in a look of its own (every hue turned, saturation and brightness scaled), features and all.
    share = float(train_cfg.extra.get("recolour_share", 0.0))
    if not 0.0 <= share <= 1.0:
        raise UsageError(f"train extra.recolour_share = {share}: a share of the training videos, 0 to 1")
    copies = []
    if share:
        fit, _ = hold_out([v.key for v in videos], train_cfg)
        chosen = set(random.Random(train_cfg.seed).sample(fit, round(share * len(fit))))
        copies = [dataclasses.replace(v, key=f.key, frames=f) for v in videos if v.key in chosen
                  for f in [recoloured(v.frames, 1, train_cfg.seed)]]
    select_device(device)  # a UsageError for --device cuda without a GPU, before any work
    with training_world(device) as world:
        return _train_videos(videos + copies, data, out, model_cfg, train_cfg, names, step, features_dir, resume,
                             progress, world)


def _train_videos(videos, data, out, model_cfg, train_cfg, names, step, features_dir, resume, progress,
                  world: World) -> dict[str, TrainResult]:
    """Features (computed by rank 0 where missing), clips, then one model per variant name."""
    from rsk.captioner.config import variant_config
    from rsk.captioner.features import clip_box, dataset_features, default_features_dir, recoloured, sample_clips

    def features():
        return dataset_features(videos, train_cfg.backbone, train_cfg.frame_stride, Path(data), features_dir,
                                threads=train_cfg.threads, progress=progress and world.primary)

    store = features() if world.primary else None  # one process computes what is missing
    world.barrier()
    store = store or features()  # the others find it complete
    clips = []
    for v in videos:
        boxes = v.target_boxes()
        for s, e, text in sample_clips(v, train_cfg.clip_len, step):
            box = clip_box(boxes, s, e, train_cfg.frame_stride)
            clips.append(ClipRecord(v.key, s, e, text, box=box, frame_size=tuple(v.frame_size) if box else None))
    if not clips:
        raise DatasetError(f"{data}: no annotated clip of {train_cfg.clip_len} frames in the training videos")
    jobs = [(model_cfg.variant, model_cfg, Path(out))] if not names else \
        [(name, variant_config(name, model_cfg), Path(out) / name) for name in names]
    results = {}
    for name, cfg, where in jobs:
        results[name] = train(store, clips, cfg, train_cfg, where, resume, progress, world)
        if world.primary and results[name].best.is_file():
            held = set(results[name].val_videos)
            # the held-out videos once more in a look of their own, for the calibration (never trained on)
            copies = [dataclasses.replace(v, key=f.key, frames=f) for v in videos if v.key in held
                      for f in [recoloured(v.frames, 1, train_cfg.seed)]]
            # in rsk's cache beside the dataset's default features, never in a --features folder (that one
            # is read as it is: `rsk features` made it, and training must not change it)
            looks = default_features_dir(Path(data), train_cfg.backbone, train_cfg.frame_stride)
            looks = looks.with_name(looks.name + "-calibration")
            again = dataset_features(copies, train_cfg.backbone, train_cfg.frame_stride, Path(data), looks,
                                     threads=train_cfg.threads, progress=progress) if copies else None
            calibrate_checkpoint(results[name].best, store, [c for c in clips if c.video in held], again)
    return results


def calibrate_checkpoint(path: Path, store: FeatureStore, val_clips: list[ClipRecord],
                         recoloured_store: FeatureStore | None = None, batch: int = 64) -> dict | None:
    """Fit the sentence-confidence calibration (captioner.calibration) of a trained checkpoint on its
    held-out validation clips, greedy as `rsk caption` decodes: the clips as they are and, with
    `recoloured_store` (the same videos as recoloured copies, features.recoloured, key `<video>~look1`),
    in a look never trained on, each with its whitened energy (captioner.familiarity). Kept in the
    checkpoint and its ONNX form."""
    from rsk.captioner.calibration import fit_calibration
    from rsk.captioner.familiarity import whitened_energy
    from rsk.captioner.features import LOOK
    from rsk.captioner.model import model_from_checkpoint

    if not val_clips:
        return None
    ckpt = read_checkpoint(path)
    model = model_from_checkpoint(ckpt, path)
    stride = model.train_config.frame_stride
    whitening = ckpt["info"].get("familiarity") or {}
    weight = np.asarray(whitening.get("weight", []), np.float32)
    bias = np.asarray(whitening.get("bias", []), np.float32)
    sources = [(store, "")] + ([(recoloured_store, f"{LOOK}1")] if recoloured_store is not None else [])
    probs, right, energies = [], [], []
    for source, suffix in sources:
        for b in range(0, len(val_clips), batch):
            chunk = val_clips[b : b + batch]
            feats = np.stack([source.clip(c.video + suffix, c.start, c.end, stride) for c in chunk])  # (B, T, C, H, W)
            for c, f, cap in zip(chunk, feats, model.caption_batch(feats, [(c.start, c.end) for c in chunk], sampled=True)):
                probs.append(cap.probs)
                right.append(cap.text == c.caption)
                energies.append(whitened_energy(np.asarray(f, np.float32), weight, bias) if weight.size else 0.0)
    ckpt["info"]["calibration"] = fit_calibration(probs, right, energies if weight.size else None)
    save_checkpoint(path, ckpt)
    from rsk.captioner.export import export_captioner
    from rsk.captioner.model import load_checkpoint
    from rsk.captioner.runtime import export_path

    export_captioner(load_checkpoint(path), export_path(path))  # the ONNX form carries what the .pt says
    return ckpt["info"]["calibration"]
