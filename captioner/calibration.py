"""A caption's confidence as a probability that the whole sentence is right (Platt scaling).

    params = fit_calibration(word_probs_per_clip, right_per_clip, energies)  # on held-out clips
    p = sentence_probability(caption.probs, params, energy)                  # 0..1

The decoder's word probabilities multiply into the probability of its sentence under the model,
which an over- or under-confident network gets wrong by a factor; a logistic map of the log of that
product and of the clip's whitened feature energy (rsk.captioner.familiarity: how unlike the training
frames it looks), fitted on the clips the training held out as they are and recoloured into looks never
trained on (`rsk train` stores it in the checkpoint as `info["calibration"]`), turns it into how often
such sentences are right, and how much less often when the clip looks unfamiliar.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

FLOOR = 1e-6  # the smallest word probability counted: one word never takes the log to -inf


def log_product(probs: Sequence[float]) -> float:
    return float(sum(math.log(max(FLOOR, float(p))) for p in probs)) if len(probs) else math.log(FLOOR)


def fit_calibration(word_probs: Sequence[Sequence[float]], right: Sequence[bool],
                    energies: Sequence[float] | None = None, iterations: int = 100) -> dict:
    """Platt scaling: P(right) = sigmoid(a * log prod(p) + c * energy + b) (c = 0 without energies), by
    Newton's method on the log-likelihood, with a tiny ridge so that separable clips still give finite
    parameters."""
    x1 = np.array([log_product(p) for p in word_probs], np.float64)
    if len(x1) == 0:
        raise ValueError("no clips to calibrate on")
    x2 = np.asarray(energies, np.float64) if energies is not None else np.zeros_like(x1)
    y = np.array([1.0 if r else 0.0 for r in right], np.float64)
    X = np.stack([x1, x2, np.ones_like(x1)], 1)  # (N, 3)
    # Platt's targets: a little away from 0 and 1, by the class counts
    positives, negatives = y.sum(), len(y) - y.sum()
    t = np.where(y > 0, (positives + 1) / (positives + 2), 1 / (negatives + 2))
    theta = np.array([1.0, 0.0, 0.0])
    ridge = np.array([1e-3, 1e-3 if energies is not None else 1e6, 1e-9])  # no energies: c stays 0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(X @ theta, -50, 50)))
        g = X.T @ (p - t) + ridge * theta
        h = (X * (p * (1 - p))[:, None]).T @ X + np.diag(ridge)
        step = np.linalg.solve(h, g)
        theta = theta - step
        if np.abs(step).max() < 1e-10:
            break
    a, c, b = (float(v) for v in theta)
    return {"a": a, "c": c, "b": b, "clips": int(len(x1)), "right": int(positives)}


def sentence_probability(probs: Sequence[float], params: dict | None, energy: float | None = None) -> float:
    """The calibrated probability that a caption with these word probabilities is right, for a clip of
    this whitened energy; without calibration parameters, the plain product of the word probabilities."""
    if not params:
        return float(math.exp(log_product(probs)))
    z = params["a"] * log_product(probs) + params.get("c", 0.0) * (energy or 0.0) + params["b"]
    return float(1.0 / (1.0 + math.exp(-max(-50.0, min(50.0, z)))))
