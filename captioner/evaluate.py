"""Scoring captions: BLEU-1..4, METEOR, ROUGE-L, CIDEr (coco-caption code) and the attention pointing game.

    scores = score_captions({"c1": ["wam grasp glass_cup"]}, {"c1": "wam grasp glass_cup"})
    report = evaluate_model(model, store, clips)        # per split, plus "all"
    markdown_table([report, ...])                         # the paper's Table I layout

References are the ground truth and hypotheses the predictions (cut at EOS by the vocabulary): the
coco-caption scorers are asymmetric, and the authors passed them the other way round.
"""
from __future__ import annotations

import contextlib
import io
import math
import shutil
from pathlib import Path
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from rsk.errors import RskError

METRICS = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "METEOR", "ROUGE-L", "CIDEr")
SPLIT_ORDER = ("stream", "unknown", "complex", "all")


class MeteorJar:
    """One METEOR Java process (it takes many seconds to start), reused for every score; a context manager."""

    def __init__(self) -> None:
        from pycocoevalcap.meteor.meteor import Meteor

        if shutil.which("java") is None:
            raise RskError("METEOR needs a Java runtime (apt-get install default-jre-headless); or pass --no-meteor")
        self._meteor = Meteor()

    def score(self, gts: dict[str, list[str]], res: dict[str, list[str]]) -> float:
        return float(self._meteor.compute_score(gts, res)[0])

    def close(self) -> None:
        proc = self._meteor.meteor_p
        with contextlib.suppress(Exception):
            proc.stdin.close()
        with contextlib.suppress(Exception):
            proc.kill()
            proc.wait(timeout=10)

    def __enter__(self) -> MeteorJar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def score_captions(references: Mapping[str, Sequence[str]], hypotheses: Mapping[str, str],
                   meteor: MeteorJar | bool = True) -> dict[str, float]:
    """Corpus scores: `references` clip id -> ground-truth sentences, `hypotheses` clip id -> prediction.

    METEOR runs the Java jar pycocoevalcap ships (pass a MeteorJar to reuse one process, or False
    where Java is not installed: METEOR is then NaN).
    """
    from pycocoevalcap.bleu.bleu import Bleu
    from pycocoevalcap.cider.cider import Cider
    from pycocoevalcap.rouge.rouge import Rouge

    if set(references) != set(hypotheses):
        raise ValueError("references and hypotheses must have the same clip ids")
    if not references:
        return {m: math.nan for m in METRICS}
    gts = {k: [" ".join(r.split()) for r in refs] for k, refs in references.items()}
    res = {k: [" ".join(hypotheses[k].split())] for k in references}
    if any(not refs for refs in gts.values()):
        raise ValueError("every clip needs at least one reference sentence")
    out: dict[str, float] = {}
    with contextlib.redirect_stdout(io.StringIO()):  # BleuScorer prints its n-gram counts
        bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    out.update({f"BLEU-{n + 1}": float(b) for n, b in enumerate(bleu)})
    if isinstance(meteor, MeteorJar):
        out["METEOR"] = meteor.score(gts, res)
    elif meteor:
        with MeteorJar() as jar:
            out["METEOR"] = jar.score(gts, res)
    else:
        out["METEOR"] = math.nan
    out["ROUGE-L"] = float(Rouge().compute_score(gts, res)[0])
    out["CIDEr"] = float(Cider().compute_score(gts, res)[0])
    return {m: out[m] for m in METRICS}


def attention_peak(attention: np.ndarray, frame_size: tuple[int, int]) -> tuple[float, float]:
    """Peak (x, y) in frame pixels of a clip's attention (T, h, w) averaged over time and upsampled
    bilinearly to the frame (the backbone resizes, never crops, so the map covers the frame)."""
    import cv2

    height, width = frame_size
    mean = np.asarray(attention, np.float32).mean(axis=0)  # (h, w)
    up = cv2.resize(mean, (width, height), interpolation=cv2.INTER_LINEAR)  # (H, W)
    y, x = np.unravel_index(int(np.argmax(up)), up.shape)
    return float(x), float(y)


def point_hits(peak: tuple[float, float], box: Sequence[float], tolerance: float = 0.0) -> bool:
    x, y = peak
    x0, y0, x1, y1 = box
    return x0 - tolerance <= x <= x1 + tolerance and y0 - tolerance <= y <= y1 + tolerance


@dataclass
class SplitScores:
    split: str
    clips: int
    scores: dict[str, float]
    pointing: float | None  # share of clips whose attention peak lies in the target's box
    pointing_clips: int = 0
    pointing_chance: float | None = None  # mean share of the frame the target boxes cover


@dataclass
class EvaluationReport:
    """One model's scores on every evaluation split and on all of them pooled."""

    variant: str
    checkpoint: str
    splits: dict[str, SplitScores] = field(default_factory=dict)
    predictions: list[dict] = field(default_factory=list)
    info: dict = field(default_factory=dict)  # from the checkpoint: epochs, clips, sizes

    def ordered(self) -> list[SplitScores]:
        known = [self.splits[s] for s in SPLIT_ORDER if s in self.splits]
        return known + [v for k, v in sorted(self.splits.items()) if k not in SPLIT_ORDER]


def markdown_table(reports: Sequence[EvaluationReport]) -> str:
    """The paper's Table I layout: one row per split and model, scores to three decimals."""
    head = "| Split | Model | B-1 | B-2 | B-3 | B-4 | METEOR | ROUGE-L | CIDEr | Pointing | Clips |"
    rule = "|" + "---|" * 11
    rows = [head, rule]
    splits: list[str] = []
    for r in reports:
        for s in r.ordered():
            if s.split not in splits:
                splits.append(s.split)

    def fmt(v: float | None) -> str:
        return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"

    for split in splits:
        for r in reports:
            s = r.splits.get(split)
            if s is None:
                continue
            rows.append(f"| {split} | {r.variant} | " + " | ".join(fmt(s.scores[m]) for m in METRICS)
                        + f" | {fmt(s.pointing)} | {s.clips} |")
    return "\n".join(rows) + "\n"


def group_scores(split_of: Mapping[str, str], references: Mapping[str, Sequence[str]],
                 hypotheses: Mapping[str, str], hits: Mapping[str, bool], meteor: MeteorJar | bool = True) -> dict[str, SplitScores]:
    """Scores per split and pooled ("all"); CIDEr's document frequencies come from each scored set."""
    groups: dict[str, list[str]] = defaultdict(list)
    for key, split in split_of.items():
        groups[split].append(key)
    groups["all"] = list(split_of)
    out = {}
    for split, keys in groups.items():
        pointed = [hits[k] for k in keys if k in hits]
        out[split] = SplitScores(
            split, len(keys),
            score_captions({k: references[k] for k in keys}, {k: hypotheses[k] for k in keys}, meteor=meteor),
            float(np.mean(pointed)) if pointed else None, len(pointed))
    return out


def evaluate_dataset(data: Path, checkpoints: Sequence[Path] = (), variants_dir: Path | None = None,
                     splits: Sequence[str] = (), beam_size: int = 1, meteor: bool = True,
                     features_dir: Path | None = None, progress: bool = False, batch: int = 64) -> list[EvaluationReport]:
    """Caption every evaluation clip of a dataset (the authors' sampler: L frames, a clip every floor(L/2))
    with each checkpoint, then score per split; the pointing game uses the generator's target boxes."""
    import sys

    from tqdm import tqdm

    from rsk.captioner.config import VARIANTS
    from rsk.captioner.features import clip_box, dataset_features, load_labelled, sample_clips
    from rsk.captioner.model import load_checkpoint
    from rsk.errors import CheckpointError, DatasetError, UsageError

    paths = [Path(p) for p in checkpoints]
    if variants_dir is not None:
        found = [Path(variants_dir) / v / "best.pt" for v in VARIANTS if (Path(variants_dir) / v / "best.pt").is_file()]
        if not found:
            raise CheckpointError(f"{variants_dir}: no <variant>/best.pt inside (train them with `rsk train --all-variants`)")
        paths += found
    if not paths:
        from rsk.captioner.model import default_checkpoint

        paths = [default_checkpoint()]
    if beam_size < 1:
        raise UsageError(f"--beam {beam_size}: must be at least 1")
    models = [load_checkpoint(p) for p in paths]
    videos = [v for v in load_labelled(Path(data)) if v.split != "train"]
    unknown = set(splits) - {v.split for v in videos}
    if unknown:
        raise UsageError(f"no evaluation videos of split(s) {', '.join(sorted(unknown))} in {data}")
    videos = [v for v in videos if not splits or v.split in splits]
    if not videos:
        raise DatasetError(f"{data}: no evaluation videos (only training ones); make them with `rsk synth --split all`")
    jar = MeteorJar() if meteor else None
    reports = []
    try:
        for model in models:
            length = model.clip_len
            store = dataset_features(videos, model.backbone["name"], model.frame_stride, Path(data),
                                     features_dir, threads=model.train_config.threads, progress=progress)
            clip_list = []  # (id, video, start, end, reference, box | None)
            for v in videos:
                boxes = v.target_boxes()
                for s, e, text in sample_clips(v, length, max(1, length // 2)):
                    box = clip_box(boxes, s, e, model.frame_stride)
                    clip_list.append((f"{v.key}:{s}-{e}", v, s, e, text, box))
            hyps, refs, split_of, hits, chance, preds = {}, {}, {}, {}, {}, []
            bar = tqdm(total=len(clip_list), desc=f"captioning ({model.model_config.variant})", unit="clip",
                       file=sys.stderr, disable=not progress, leave=False)
            for b in range(0, len(clip_list), batch):
                chunk = clip_list[b : b + batch]
                stride = model.frame_stride
                feats = np.stack([store.clip(v.key, s, e, stride) for _, v, s, e, _, _ in chunk])  # (B, T, C, H, W)
                captions = model.caption_batch(feats, [(s, e) for _, _, s, e, _, _ in chunk], beam_size=beam_size,
                                               sampled=True)
                for (cid, v, s, e, text, box), cap in zip(chunk, captions):
                    hyps[cid], refs[cid], split_of[cid] = cap.text, [text], v.split
                    hit = None
                    if box is not None and cap.attention is not None:
                        hit = point_hits(attention_peak(cap.attention, v.frame_size), box)
                        hits[cid] = hit
                        chance[cid] = ((box[2] - box[0]) * (box[3] - box[1])) / (v.frame_size[0] * v.frame_size[1])
                    preds.append({"clip": cid, "split": v.split, "start_frame": s, "end_frame": e, "reference": text,
                                  "prediction": cap.text, "confidence": round(cap.confidence, 4), "pointing_hit": hit})
                bar.update(len(chunk))
            bar.close()
            groups = group_scores(split_of, refs, hyps, hits, meteor=jar if jar is not None else False)
            for name, g in groups.items():
                keys = [k for k in chance if name == "all" or split_of[k] == name]
                g.pointing_chance = float(np.mean([chance[k] for k in keys])) if keys else None
            info = {k: model.info.get(k) for k in ("best_epoch", "epoch", "train_clips", "val_clips")}
            info.update(train_videos=len(model.info.get("train_videos", [])), val_videos=len(model.info.get("val_videos", [])),
                        hidden=model.model_config.hidden, parameters=sum(p.numel() for p in model.net.parameters()),
                        sha256_12=model.sha256_12)
            reports.append(EvaluationReport(model.model_config.variant, str(model.path), groups, preds, info))
    finally:
        if jar is not None:
            jar.close()
    return reports


def predictions_jsonl(reports: Sequence[EvaluationReport]) -> str:
    import json

    return "".join(json.dumps({"variant": r.variant, **p}) + "\n" for r in reports for p in r.predictions)


def results_page(reports: Sequence[EvaluationReport], data: object, beam_size: int, command: str = "") -> str:
    """docs/results.md: the table, how it was made, and what the numbers mean."""
    lines = [
        "# Results: the captioner on the synthetic evaluation splits",
        "",
        "Generated by `rsk evaluate` (do not edit by hand; `make model` rebuilds it). Scores are the",
        "coco-caption code (pycocoevalcap) with references = ground truth and hypotheses = predictions",
        f"cut at EOS ({'greedy decoding' if beam_size == 1 else f'beam {beam_size}'}); clips are sampled as the authors do",
        "(L frames, a new clip every floor(L/2), labelled by the segment holding the last frame).",
        "*Pointing* is the attention pointing game: the peak of a clip's time-averaged attention, upsampled",
        "to the frame, inside the box of its action's target (the union of the target's boxes over the",
        "frames the model sees); models without attention have none. *Chance* is the mean share of the",
        "frame those boxes cover (what a random point would score). Model selection used the validation",
        "part of the training videos only; the analysis of these numbers is in docs/training.md.",
        "",
        markdown_table(reports).rstrip(),
        "",
        "| Split | Pointing chance |",
        "|---|---|",
    ]
    first = reports[0] if reports else None
    if first is not None:
        for s in first.ordered():
            chance = getattr(s, "pointing_chance", None)
            lines.append(f"| {s.split} | {'–' if chance is None else f'{chance:.3f}'} |")
    lines += ["", "For scale, the paper's Table I on the real RS-RGBD data (its scoring had references and",
              "hypotheses swapped, and selected the checkpoint on the evaluation split): seq2seq-concat-att",
              "B-4 0.581, METEOR 0.477, ROUGE-L 0.784, CIDEr 4.027; EDNet 0.580 / 0.463 / 0.766 / 3.879.", "",
              "| Model | Best epoch | Training clips (videos) | Validation clips (videos) | Hidden | Parameters | Checkpoint |",
              "|---|---|---|---|---|---|---|"]
    for r in reports:
        i = r.info
        lines.append(f"| {r.variant} | {i.get('best_epoch')} | {i.get('train_clips')} ({i.get('train_videos')}) "
                     f"| {i.get('val_clips')} ({i.get('val_videos')}) | {i.get('hidden')} | {i.get('parameters')} "
                     f"| `{r.checkpoint}` (sha256 {i.get('sha256_12')}…) |")
    lines += ["", f"Data: `{data}`; command:", "", "```sh", command or "rsk evaluate", "```"]
    return "\n".join(lines) + "\n"
