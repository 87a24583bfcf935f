"""The scores of rsk.kb.evaluation.metrics, each against a value worked out by hand in the comment."""
from __future__ import annotations

import math

import pytest

from rsk.kb.evaluation.metrics import (
    accuracy,
    auroc,
    balanced_accuracy,
    calibration_bins,
    expected_calibration_error,
    hierarchical_prf,
)


def test_accuracy():
    assert accuracy([True, False, True, True]) == 0.75
    assert math.isnan(accuracy([]))


def test_balanced_accuracy_is_the_mean_recall_of_the_true_classes():
    # human: 1 of 1 right; robot: 2 of 3 right -> (1 + 2/3) / 2 = 5/6
    truth = ["human", "robot", "robot", "robot"]
    said = ["human", "human", "robot", "robot"]
    assert balanced_accuracy(truth, said) == pytest.approx(5 / 6)
    # always "robot": human recall 0, robot recall 1 -> 0.5, whatever the share of robots
    assert balanced_accuracy(truth, ["robot"] * 4) == 0.5
    # a prediction that is no class (None) is a miss and adds no class: robot 1 of 2 -> (1 + 1/2) / 2
    assert balanced_accuracy(["human", "robot", "robot"], ["human", None, "robot"]) == pytest.approx(0.75)
    assert math.isnan(balanced_accuracy([], []))
    with pytest.raises(ValueError):
        balanced_accuracy(["human"], [])


def test_hierarchical_precision_recall_f1():
    # clip 1: glass_cup said glass_mug; shared: Container, PhysicalObject -> 2 of 4 said, 2 of 4 true
    # clip 2: plastic_bottle, nothing said -> 0 of 0 said, 0 of 3 true
    # hP = 2 / 4 = 0.5; hR = 2 / (4 + 3) = 2/7; hF = 2 * 0.5 * 2/7 / (0.5 + 2/7) = 4/11
    pairs = [
        ({"GlassCup", "Cup", "Container", "PhysicalObject"}, {"GlassMug", "Mug", "Container", "PhysicalObject"}),
        ({"PlasticBottle", "Bottle", "Container"}, set()),
    ]
    hp, hr, hf = hierarchical_prf(pairs)
    assert hp == pytest.approx(0.5) and hr == pytest.approx(2 / 7) and hf == pytest.approx(4 / 11)
    # an ancestor said for its descendant: full precision, partial recall (1 + 1 of 3 true)
    hp, hr, hf = hierarchical_prf([({"PlasticBottle", "Bottle", "Container"}, {"Bottle", "Container"})])
    assert (hp, hr) == (1.0, pytest.approx(2 / 3)) and hf == pytest.approx(0.8)
    # right everywhere: 1, 1, 1; nothing shared: 0 precision and recall, F1 0
    assert hierarchical_prf([({"A", "B"}, {"A", "B"})]) == (1.0, 1.0, 1.0)
    assert hierarchical_prf([({"A"}, {"B"})]) == (0.0, 0.0, 0.0)
    assert all(math.isnan(v) for v in hierarchical_prf([]))


def test_expected_calibration_error_equal_width_bins():
    conf = [0.95, 0.85, 0.15, 0.25, 0.9]
    right = [True, False, False, False, True]
    # 10 bins: [0.9, 1.0] holds 0.95 and 0.9 (mean 0.925, both right: gap 0.075, weight 2/5) -> 0.03;
    # [0.8, 0.9) 0.85 wrong -> 0.85 / 5 = 0.17; [0.1, 0.2) 0.15 wrong -> 0.03; [0.2, 0.3) 0.25 wrong -> 0.05
    assert expected_calibration_error(conf, right, bins=10) == pytest.approx(0.28)
    # one bin: |accuracy 2/5 - mean confidence 3.1/5| = 0.22
    assert expected_calibration_error(conf, right, bins=1) == pytest.approx(0.22)
    bins = calibration_bins(conf, right, bins=10)
    assert [b[0] for b in bins] == [0, 1, 1, 0, 0, 0, 0, 0, 1, 2]
    assert bins[9][1:] == (pytest.approx(0.925), 1.0)
    # a confidence of exactly 1 falls in the last bin, 0 in the first
    assert [b[0] for b in calibration_bins([1.0, 0.0], [True, False], bins=4)] == [1, 0, 0, 1]
    assert expected_calibration_error([1.0, 0.0], [True, False]) == 0.0
    assert math.isnan(expected_calibration_error([], []))
    with pytest.raises(ValueError):
        expected_calibration_error([1.5], [True])


def test_auroc_counts_pairs_and_half_ties():
    # right clips 0.9 and 0.7, wrong 0.8, 0.6, 0.4: 0.9 beats 3, 0.7 beats 2 of 3 -> 5/6
    assert auroc([0.9, 0.8, 0.7, 0.6, 0.4], [True, False, True, False, False]) == pytest.approx(5 / 6)
    # ties count one half: (0.5 + 1) / 2
    assert auroc([0.5, 0.5, 0.2], [True, False, False]) == pytest.approx(0.75)
    assert auroc([0.1, 0.9], [True, False]) == 0.0
    # one kind only: undefined
    assert math.isnan(auroc([0.2, 0.3], [True, True]))
