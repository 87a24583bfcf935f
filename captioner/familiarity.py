"""How familiar a clip looks to a model: the distance of its features from the training frames'.

    gauge = familiarity_gauge(model)          # None when the checkpoint cannot tell
    energy, p = gauge(features)               # features (L, C, H, W) of one clip -> its whitened energy
                                              # and P(like the training clips), 0..1

The shipped captioner whitens its backbone channels with a PCA of the training frames (the frozen
`proj` layer: unit variance per component), so the mean squared whitened feature of a training-like
frame is about 1 per component, and a squared Mahalanobis distance is one matrix product away. The
checkpoint keeps the distribution of that score over its held-out validation clips (`info
["familiarity"]`: median and 99th percentile, and the whitening itself so that either runtime can
score a clip; written by `rsk train`); a clip scoring past the 99th percentile is unlike anything the
model was trained on: real camera footage scores 1.7-3.3 where the synthetic validation clips stay
under 1.3 (and rendered objects in unseen colours, 1.5-2.0). How much the model's words can still be
trusted at a given energy is the calibration's business (captioner.calibration).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np


def whitened_energy(features: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> float:
    """Mean over frames, cells and components of the squared whitened features of (T, C, H, W)."""
    t, c, h, w = features.shape
    x = np.asarray(features, np.float32).transpose(0, 2, 3, 1).reshape(-1, c)  # (T*H*W, C)
    z = x @ weight.T + bias  # (N, D)
    return float(np.mean(z * z))


def familiarity(score: float, stats: dict) -> float:
    """P(in the training distribution) for a score, from the validation clips' median and 99th
    percentile: 0.5 at the 99th percentile, falling off over half the median-to-p99 spread."""
    p50, p99 = float(stats["p50"]), float(stats["p99"])
    width = max(1e-6, (p99 - p50) / 2)
    return 1.0 / (1.0 + math.exp(min(60.0, (score - p99) / width)))


def familiarity_gauge(model) -> Callable[[np.ndarray], tuple[float, float]] | None:
    """A function of one clip's (L, C, H, W) features -> (whitened energy, P(like the training clips)),
    or None when the checkpoint keeps no validation statistics and whitening."""
    stats = (getattr(model, "info", None) or {}).get("familiarity")
    if not stats or "weight" not in stats:
        return None
    weight = np.asarray(stats["weight"], np.float32)
    bias = np.asarray(stats["bias"], np.float32)
    stride = max(1, int(getattr(model.train_config, "frame_stride", 1) or 1))

    def gauge(features: np.ndarray, sampled: bool = False) -> tuple[float, float]:
        """`sampled`: the features are already the frames the model reads (another frame rate)."""
        energy = whitened_energy(np.asarray(features) if sampled else np.asarray(features)[::stride], weight, bias)
        return energy, familiarity(energy, stats)

    return gauge


def validation_statistics(scores: list[float], weight: np.ndarray, bias: np.ndarray) -> dict:
    """What a checkpoint keeps: the median and 99th percentile of its validation clips' scores, and the
    whitening (D, C) weight and (D,) bias that scores a clip."""
    a = np.asarray(scores, np.float64)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "clips": int(a.size),
            # at the precision of the checkpoint's own weights (best.pt keeps them as float16)
            "weight": np.asarray(weight, np.float16).astype(np.float32).tolist(),
            "bias": np.asarray(bias, np.float16).astype(np.float32).tolist()}
