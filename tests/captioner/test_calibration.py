"""A clip's familiarity to its model and the calibrated probability that its caption is right."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rsk.captioner.calibration import fit_calibration, log_product, sentence_probability
from rsk.captioner.familiarity import familiarity, familiarity_gauge, validation_statistics, whitened_energy


def test_whitened_energy_is_the_mean_squared_whitened_feature():
    feats = np.zeros((2, 3, 2, 2), np.float32)
    feats[:, 0] = 2.0  # channel 0 is 2 everywhere
    weight = np.eye(3, dtype=np.float32)
    assert whitened_energy(feats, weight, np.zeros(3, np.float32)) == pytest.approx(4 / 3)
    assert whitened_energy(feats, weight, np.array([-2, 0, 0], np.float32)) == pytest.approx(0.0)


def test_familiarity_is_even_at_the_99th_percentile_and_falls_beyond():
    stats = {"p50": 1.0, "p99": 1.25}
    assert familiarity(1.25, stats) == pytest.approx(0.5)
    assert familiarity(1.0, stats) > 0.85 and familiarity(2.0, stats) < 0.01
    assert familiarity(1.1, stats) > familiarity(1.3, stats)


def test_the_gauge_reads_the_whitening_the_checkpoint_keeps():
    class Model:
        info = {"familiarity": validation_statistics([1.0, 1.1, 1.2], np.eye(3), np.zeros(3))}

        class train_config:
            frame_stride = 2

    gauge = familiarity_gauge(Model())
    feats = np.ones((4, 3, 2, 2), np.float32)
    energy, p = gauge(feats)
    assert energy == pytest.approx(1.0) and 0.5 < p < 1.0
    Model.info = {"familiarity": {"p50": 1.0, "p99": 1.2}}  # an older checkpoint without the whitening
    assert familiarity_gauge(Model()) is None


def test_platt_scaling_recovers_how_often_sentences_are_right():
    rng = np.random.default_rng(0)
    n = 4000
    logp = rng.uniform(-4, 0, n)  # the model's log-probability of its sentence
    energy = rng.uniform(0.9, 2.0, n)  # how unfamiliar each clip looks
    true = 1 / (1 + np.exp(-(1.5 * logp - 4.0 * (energy - 1.0) + 1.0)))  # right less often when unfamiliar
    right = rng.random(n) < true
    probs = [[math.exp(v)] for v in logp]
    params = fit_calibration(probs, right, energy)
    assert params["a"] == pytest.approx(1.5, abs=0.3) and params["c"] == pytest.approx(-4.0, abs=0.6)
    predicted = np.array([sentence_probability(p, params, e) for p, e in zip(probs, energy)])
    bins = np.clip((predicted * 10).astype(int), 0, 9)
    ece = sum(abs(predicted[bins == b].mean() - right[bins == b].mean()) * (bins == b).mean()
              for b in range(10) if (bins == b).any())
    assert ece < 0.03
    assert sentence_probability([0.9], params, 2.5) < sentence_probability([0.9], params, 1.0)


def test_without_energies_the_calibration_ignores_them_and_without_parameters_it_is_the_product():
    params = fit_calibration([[0.9, 0.8], [0.2, 0.5], [0.95, 0.9], [0.3, 0.1]], [True, False, True, False])
    assert params["c"] == pytest.approx(0.0, abs=1e-4)
    assert sentence_probability([0.5, 0.5], None) == pytest.approx(0.25)
    assert log_product([0.0]) == pytest.approx(math.log(1e-6))
