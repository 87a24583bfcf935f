"""How well steps match ground truth: boundary F1 within a tolerance, command accuracy per clip, next-step accuracy.

    f1 = boundary_f1([1.0, 4.1], [1.2, 4.0, 7.0], tolerance=0.5).f1      # 0.8

Generic over any annotated video: ground truth is a list of (start s, end s, sentence) segments.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence


@dataclass
class BoundaryScore:
    matched: int
    predicted: int
    truth: int

    @property
    def precision(self) -> float:
        return self.matched / self.predicted if self.predicted else 0.0

    @property
    def recall(self) -> float:
        return self.matched / self.truth if self.truth else 0.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0

    def __add__(self, other: "BoundaryScore") -> "BoundaryScore":
        return BoundaryScore(self.matched + other.matched, self.predicted + other.predicted, self.truth + other.truth)


def boundary_f1(predicted: Sequence[float], truth: Sequence[float], tolerance: float = 0.5) -> BoundaryScore:
    """One-to-one matching of predicted to true boundaries within ±tolerance seconds, closest pairs first."""
    pairs = sorted((abs(p - t), i, j) for i, p in enumerate(predicted) for j, t in enumerate(truth)
                   if abs(p - t) <= tolerance)
    used_p: set[int] = set()
    used_t: set[int] = set()
    for _, i, j in pairs:
        if i not in used_p and j not in used_t:
            used_p.add(i)
            used_t.add(j)
    return BoundaryScore(len(used_p), len(predicted), len(truth))


def truth_boundaries(segments: Sequence[tuple[float, float, str]], gap: float = 0.1) -> list[float]:
    """Times where one annotated segment gives way to another with a different sentence."""
    out = []
    for (a0, b0, t0), (a1, b1, t1) in zip(segments, segments[1:]):
        if t0 != t1 and a1 - b0 <= gap:
            out.append((b0 + a1) / 2)
    return out


def step_boundaries(steps, within: tuple[float, float] | None = None) -> list[float]:
    """Times between consecutive steps (inside `within`, the annotated span, when given)."""
    out = [s.end for s in steps[:-1]]
    if within is not None:
        out = [t for t in out if within[0] <= t <= within[1]]
    return out


def sentence_at(segments: Sequence[tuple[float, float, str]], t: float) -> str | None:
    for a, b, text in segments:
        if a <= t < b:
            return text
    return None
