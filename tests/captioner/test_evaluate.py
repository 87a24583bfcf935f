"""Metrics on hand-checked pairs, with references = ground truth and hypotheses = predictions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rsk.captioner.evaluate import attention_peak, group_scores, markdown_table, point_hits, score_captions, EvaluationReport

REF = "wam pour cold_water from glass_cup"  # 5 words
HYP = "wam pour cold_water"  # 3 words, all in the reference


def test_bleu1_and_rouge_by_hand_and_argument_order():
    right = score_captions({"c": [REF]}, {"c": HYP}, meteor=False)
    # BLEU-1: precision 3/3, brevity penalty exp(1 - 5/3)
    assert right["BLEU-1"] == pytest.approx(math.exp(1 - 5 / 3), abs=1e-6)
    # ROUGE-L (beta 1.2): LCS 3, P = 1, R = 3/5 -> (1 + b^2) P R / (R + b^2 P)
    b2 = 1.2**2
    assert right["ROUGE-L"] == pytest.approx((1 + b2) * 1 * 0.6 / (0.6 + b2 * 1), abs=1e-6)
    swapped = score_captions({"c": [HYP]}, {"c": REF}, meteor=False)
    # the authors' order: precision 3/5, no brevity penalty; ROUGE-L with P and R exchanged
    assert swapped["BLEU-1"] == pytest.approx(0.6, abs=1e-6)
    assert swapped["ROUGE-L"] == pytest.approx((1 + b2) * 0.6 * 1 / (1 + b2 * 0.6), abs=1e-6)
    assert right["BLEU-1"] != pytest.approx(swapped["BLEU-1"])


def test_perfect_captions():
    refs = {"a": ["wam grasp glass_cup now"], "b": ["human release paper_cup later"]}
    scores = score_captions(refs, {"a": "wam grasp glass_cup now", "b": "human release paper_cup later"}, meteor=False)
    assert scores["BLEU-4"] == pytest.approx(1.0, abs=1e-6)
    assert scores["ROUGE-L"] == pytest.approx(1.0)
    # CIDEr-D: no n-gram shared between the two references, so every n-gram has idf log 2 and each
    # of the four cosine terms is 1; x10 as coco-caption scales it
    assert scores["CIDEr"] == pytest.approx(10.0, abs=1e-6)
    assert math.isnan(scores["METEOR"])


def test_empty_prediction_scores_zero():
    scores = score_captions({"a": ["wam grasp glass_cup"]}, {"a": ""}, meteor=False)
    assert scores["BLEU-1"] == pytest.approx(0.0, abs=1e-6)
    assert scores["ROUGE-L"] == 0.0


@pytest.mark.java
@pytest.mark.slow
def test_meteor_perfect_and_order():
    right = score_captions({"c": [REF]}, {"c": HYP})
    swapped = score_captions({"c": [HYP]}, {"c": REF})
    perfect = score_captions({"c": [REF]}, {"c": REF})
    assert perfect["METEOR"] == pytest.approx(1.0, abs=1e-3)
    assert 0 < right["METEOR"] < 1 and right["METEOR"] != pytest.approx(swapped["METEOR"])


def test_pointing_game_peak_upsampled_to_the_frame():
    attention = np.zeros((4, 7, 7), np.float32)
    attention[:, 1, 5] = 1.0  # row 1, column 5 of a 7x7 map
    x, y = attention_peak(attention, (480, 640))
    # the centre of cell (1, 5) in a 640 x 480 frame
    assert abs(x - (5.5 * 640 / 7)) < 640 / 14 and abs(y - (1.5 * 480 / 7)) < 480 / 14
    assert point_hits((x, y), (450, 50, 550, 150))
    assert not point_hits((x, y), (0, 300, 100, 400))
    assert point_hits((x, y), (x + 5, y, x + 20, y + 3), tolerance=5)


def test_group_scores_and_table():
    split_of = {"a": "stream", "b": "complex"}
    refs = {"a": ["wam grasp glass_cup now"], "b": ["human release paper_cup later"]}
    hyps = {"a": "wam grasp glass_cup now", "b": "human release"}
    groups = group_scores(split_of, refs, hyps, {"a": True, "b": False}, meteor=False)
    assert set(groups) == {"stream", "complex", "all"}
    assert groups["all"].pointing == 0.5 and groups["stream"].pointing == 1.0
    table = markdown_table([EvaluationReport("seq2seq", "x.pt", groups)])
    lines = table.splitlines()
    assert lines[2].startswith("| stream | seq2seq | 1.000")
    assert lines[-1].startswith("| all |")
