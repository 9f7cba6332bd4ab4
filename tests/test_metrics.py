"""Metrics on synthetic signals whose answers are known by hand."""

import math

import numpy as np
import pytest

from dart_drake.evaluation.metrics import (
    EFFORT_WEIGHTS,
    compute_metrics,
    control_effort,
    overshoot,
    settling_time,
    steady_state_error,
)


def test_steady_state_error_is_the_mean_of_the_last_fifth():
    err = np.r_[np.ones(80), np.full(20, 0.004)]
    assert steady_state_error(err) == pytest.approx(0.004)
    err = np.r_[np.ones(80), np.linspace(0.0, 0.02, 20)]
    assert steady_state_error(err) == pytest.approx(0.01)


def test_settling_time_first_time_inside_for_good():
    t = np.arange(10) * 0.5
    err = np.array([5, 4, 3, 0.5, 2, 0.5, 0.4, 0.3, 0.3, 0.2])
    assert settling_time(t, err, 1.0) == pytest.approx(2.5)  # index 5
    assert settling_time(t, err, 10.0) == 0.0
    assert settling_time(t, np.r_[err[:-1], 3.0], 1.0) == math.inf


def test_exponential_decay_settles_where_it_enters_the_band():
    dt = 0.002
    t = np.arange(0, 20, dt)
    tau_c = 1.0
    p = np.stack([0.1 * (1 - np.exp(-t / tau_c)), np.zeros_like(t)], axis=1)
    m = compute_metrics(t, p, [0.1, 0.0])
    # e = 0.1 exp(-t): e_ss ~ 0 (mean of 0.1 e^-t over [16, 20]).
    expected_ess = 0.1 * (np.exp(-16) - np.exp(-20)) / 4
    assert m.steady_state_error_m == pytest.approx(expected_ess, rel=1e-2)
    assert m.settling_time_5mm_s == pytest.approx(np.log(0.1 / 0.005), abs=dt)
    assert m.settling_time_2pct_s == pytest.approx(np.log(50), abs=dt)
    assert m.overshoot_m == 0.0
    assert m.success and m.final_error_m < 1e-6


def test_overshoot_along_the_approach_direction():
    p = np.array([[0, 0], [0.05, 0], [0.13, 0.01], [0.1, 0]])
    assert overshoot(p, [0.1, 0.0], [0.0, 0.0]) == pytest.approx(0.03)


def test_control_effort_by_hand():
    t = np.array([0.0, 0.5, 1.0])
    tau = np.array([[1.0, 0.0], [1.0, 2.0], [3.0, 2.0]])
    w_E, w_R = EFFORT_WEIGHTS
    energy = (1 + 0 + 1 + 4 + 9 + 4) * 0.5
    rate = (2 / 0.5) ** 2 + (2 / 0.5) ** 2
    assert control_effort(t, tau) == pytest.approx(w_E * energy + w_R * rate)
    assert control_effort(t, tau, (1.0, 0.0)) == pytest.approx(energy)


def test_failure_cases():
    t = np.arange(5) * 0.1
    with pytest.raises(ValueError, match="samples"):
        compute_metrics(t, np.zeros((4, 2)), [0, 0])
    p = np.zeros((5, 2))
    p[2, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        compute_metrics(t, p, [0, 0])
    m = compute_metrics(t, np.full((5, 2), 0.05), [0.1, 0.0])
    assert not m.success and m.settling_time_5mm_s == math.inf
    assert math.isnan(m.control_effort)
