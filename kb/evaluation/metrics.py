"""Scores over (truth, prediction) records: balanced accuracy, hierarchical P/R/F1, ECE, AUROC.

    balanced_accuracy(["human", "robot", "robot"], ["robot", "robot", "robot"])   # 0.5

Pure functions of plain Python values (no numpy, no torch), each with a hand-computed test in
tests/kb/evaluation/test_metrics.py. An empty input gives NaN, never a made-up 0 or 1.
"""
from __future__ import annotations

import math
from collections.abc import Collection, Hashable, Sequence

NAN = float("nan")


def accuracy(right: Sequence[bool]) -> float:
    """The share of True values; NaN for no values."""
    return sum(1 for r in right if r) / len(right) if right else NAN


def balanced_accuracy(truth: Sequence[Hashable], predicted: Sequence[Hashable]) -> float:
    """The mean over the true classes of each class's recall (scikit-learn's definition).

    A predicted value that is no true class (None, a word no label uses) only counts as a miss of
    the true class; classes that never occur in `truth` add no term.
    """
    if len(truth) != len(predicted):
        raise ValueError("truth and predicted must have the same length")
    if not truth:
        return NAN
    recalls = []
    for value in dict.fromkeys(truth):
        hits = [p == value for t, p in zip(truth, predicted) if t == value]
        recalls.append(sum(hits) / len(hits))
    return sum(recalls) / len(recalls)


def hierarchical_prf(pairs: Sequence[tuple[Collection[Hashable], Collection[Hashable]]]) -> tuple[float, float, float]:
    """Micro-averaged hierarchical precision, recall and F1 (Kiritchenko et al. 2005, hP/hR/hF).

    Each pair is (the true class with its ancestors, the predicted class with its ancestors):
    hP = sum |T ∩ P| / sum |P|, hR = sum |T ∩ P| / sum |T|, hF = 2 hP hR / (hP + hR). An empty
    predicted set (no object named) costs recall only; an empty true set costs precision only.
    """
    common = sum(len(set(t) & set(p)) for t, p in pairs)
    predicted = sum(len(set(p)) for _, p in pairs)
    true = sum(len(set(t)) for t, _ in pairs)
    precision = common / predicted if predicted else NAN
    recall = common / true if true else NAN
    if math.isnan(precision) or math.isnan(recall):
        f1 = NAN
    else:
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


def calibration_bins(confidences: Sequence[float], right: Sequence[bool], bins: int = 10) -> list[tuple[int, float, float]]:
    """Equal-width bins over [0, 1]: (count, mean confidence, accuracy) per bin, empty bins included
    as (0, NaN, NaN). Bin b holds b/bins <= c < (b+1)/bins; a confidence of exactly 1 joins the last."""
    if len(confidences) != len(right):
        raise ValueError("confidences and right must have the same length")
    if bins < 1:
        raise ValueError(f"bins must be at least 1, got {bins}")
    members: list[list[int]] = [[] for _ in range(bins)]
    for i, c in enumerate(confidences):
        if not 0.0 <= c <= 1.0:
            raise ValueError(f"confidence {c} is outside [0, 1]")
        members[min(int(c * bins), bins - 1)].append(i)
    out = []
    for idx in members:
        if not idx:
            out.append((0, NAN, NAN))
            continue
        out.append((len(idx), sum(confidences[i] for i in idx) / len(idx), sum(1 for i in idx if right[i]) / len(idx)))
    return out


def expected_calibration_error(confidences: Sequence[float], right: Sequence[bool], bins: int = 10) -> float:
    """ECE (Naeini et al. 2015; Guo et al. 2017): sum over equal-width bins of
    (share of the clips in the bin) x |accuracy of the bin - mean confidence of the bin|."""
    if not confidences:
        return NAN
    n = len(confidences)
    return sum(count / n * abs(acc - conf) for count, conf, acc in calibration_bins(confidences, right, bins) if count)


def auroc(scores: Sequence[float], positive: Sequence[bool]) -> float:
    """Area under the ROC curve: the chance that a random positive scores above a random negative,
    ties counting one half (the Mann-Whitney U statistic over n+ n-). NaN without both kinds."""
    if len(scores) != len(positive):
        raise ValueError("scores and positive must have the same length")
    pos = [s for s, p in zip(scores, positive) if p]
    neg = [s for s, p in zip(scores, positive) if not p]
    if not pos or not neg:
        return NAN
    # rank-sum form: O(n log n), with average ranks for ties
    ordered = sorted(range(len(scores)), key=lambda i: scores[i])
    ranks = [0.0] * len(scores)
    i = 0
    while i < len(ordered):
        j = i
        while j + 1 < len(ordered) and scores[ordered[j + 1]] == scores[ordered[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[ordered[k]] = (i + j) / 2 + 1
        i = j + 1
    rank_sum = sum(r for r, p in zip(ranks, positive) if p)
    u = rank_sum - len(pos) * (len(pos) + 1) / 2
    return u / (len(pos) * len(neg))
