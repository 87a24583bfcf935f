"""A caption's confidence as a probability that the whole sentence is right (Platt scaling).

    params = fit_calibration(word_probs_per_clip, right_per_clip)   # on held-out validation clips
    p = sentence_probability(caption.probs, params)                 # 0..1, calibrated on those clips

The decoder's word probabilities multiply into the probability of its sentence under the model,
which an over- or under-confident network gets wrong by a factor; a logistic map of the log of that
product, fitted on the clips the training held out (`rsk train` stores it in the checkpoint as
`info["calibration"]`), turns it into how often such sentences are right. It is only valid for clips
like the training ones: `rsk.captioner.familiarity` says how like they are, and the pipeline
multiplies the two.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

FLOOR = 1e-6  # the smallest word probability counted: one word never takes the log to -inf


def log_product(probs: Sequence[float]) -> float:
    return float(sum(math.log(max(FLOOR, float(p))) for p in probs)) if len(probs) else math.log(FLOOR)


def fit_calibration(word_probs: Sequence[Sequence[float]], right: Sequence[bool], iterations: int = 50) -> dict:
    """Platt scaling: P(right) = sigmoid(a * log prod(p) + b), by Newton's method on the log-likelihood
    (with a tiny ridge, so that perfectly separated clips still give finite a, b)."""
    x = np.array([log_product(p) for p in word_probs], np.float64)
    y = np.array([1.0 if r else 0.0 for r in right], np.float64)
    if len(x) == 0:
        raise ValueError("no clips to calibrate on")
    # Platt's targets: a little away from 0 and 1, by the class counts
    positives, negatives = y.sum(), len(y) - y.sum()
    t = np.where(y > 0, (positives + 1) / (positives + 2), 1 / (negatives + 2))
    a, b = 1.0, 0.0
    ridge = 1e-3
    for _ in range(iterations):
        z = np.clip(a * x + b, -50, 50)
        p = 1.0 / (1.0 + np.exp(-z))
        g = np.array([np.sum((p - t) * x) + ridge * a, np.sum(p - t)])
        w = p * (1 - p)
        h = np.array([[np.sum(w * x * x) + ridge, np.sum(w * x)], [np.sum(w * x), np.sum(w) + 1e-9]])
        step = np.linalg.solve(h, g)
        a, b = a - step[0], b - step[1]
        if np.abs(step).max() < 1e-9:
            break
    return {"a": float(a), "b": float(b), "clips": int(len(x)), "right": int(positives)}


def sentence_probability(probs: Sequence[float], params: dict | None) -> float:
    """The calibrated probability that a caption with these word probabilities is right; without
    calibration parameters, the plain product of the word probabilities."""
    if not params:
        return float(math.exp(log_product(probs)))
    z = params["a"] * log_product(probs) + params["b"]
    return float(1.0 / (1.0 + math.exp(-max(-50.0, min(50.0, z)))))
