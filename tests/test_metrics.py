"""Metrics on synthetic signals whose answers are known by hand."""

import math
from dataclasses import replace as dc_replace

import numpy as np
import pytest

from dart_drake.metrics import (
    EFFORT_WEIGHTS,
    command_rate_rms,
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


def test_settling_time_is_the_papers_band_of_1_01_times_e_ss():
    """The paper's settling time: the first time after which |e| stays within 1.01 e_ss.
    Here |e| is 10 cm for 1 s, then 10 mm, except 11.5 mm (1.15 e_ss) from 5 to 6 s: the
    paper's band counts that excursion, a 1.5 e_ss band would not."""
    dt = 0.01
    t = dt * np.arange(1000)
    err = np.where(t < 1.0, 0.1, 0.01)
    err[(t >= 5.0) & (t < 6.0)] = 0.0115
    p = np.c_[0.1 - err, np.zeros_like(t)]  # the goal at (0.1, 0): |e| = err
    m = compute_metrics(t, p, [0.1, 0.0])
    assert m.steady_state_error_m == pytest.approx(0.01, abs=1e-15)
    assert m.settling_time_s == pytest.approx(6.0, abs=1e-9)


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


# ------------------------------------------------------------------ steady command rate
# A 20 s log at 500 Hz whose command the MPC updates every T = 0.05 s (25 samples) and holds:
# the last 20 % of the 10000 samples is t in [16, 20), exactly the updates k = 320..399.
T, DT, N = 0.05, 0.002, 10000
T_LOG = DT * np.arange(N)
UPDATE = np.arange(N) // 25  # the update k in force at each sample


def _held(per_update: np.ndarray) -> np.ndarray:
    """The logged command (N, 2) from the value (k, 2) of each update k."""
    return np.asarray(per_update, dtype=float)[UPDATE]


def test_a_constant_command_has_no_rate():
    u = np.tile([0.1, -0.2], (N, 1))
    assert command_rate_rms(T_LOG, u, T) == 0.0


def test_a_command_alternating_every_0p1_s_by_hand():
    a, b = 0.05, 0.02
    k = np.arange(UPDATE[-1] + 1)
    sign = np.where((k // 2) % 2 == 0, 1.0, -1.0)  # +, +, -, -, +, ...: a flip every 0.1 s
    u = _held(np.stack([a * sign, -b * sign], axis=1))
    # Every second update steps by (2a, -2b), the others by 0: over the window's 80 updates,
    # 40 steps of 2 |(a, b)| / T and 40 of zero.
    expected = math.sqrt(40 * (2 * math.hypot(a, b) / T) ** 2 / 80)
    assert command_rate_rms(T_LOG, u, T) == pytest.approx(expected, rel=1e-12)
    assert command_rate_rms(T_LOG, u[:, :1], T) == pytest.approx(math.sqrt(2), rel=1e-12)
    # The log rate does not matter while it resolves T: every 5th sample (100 Hz).
    assert command_rate_rms(T_LOG[::5], u[::5], T) == pytest.approx(expected, rel=1e-12)
    # A 10 Hz log (a sweep's archive) sees +a, -a, +a, ...: the rate over 0.1 s, lower.
    assert command_rate_rms(T_LOG[::50], u[::50, :1], T) == pytest.approx(2 * a / 0.1,
                                                                          rel=1e-12)


def test_a_ramp_has_its_slope_as_rate_held_or_continuous():
    slope = np.array([0.03, -0.04])  # |slope| = 0.05 rad/s
    continuous = T_LOG[:, None] * slope[None, :]
    staircase = _held(T * np.arange(UPDATE[-1] + 1)[:, None] * slope[None, :])
    for u in (continuous, staircase):
        assert command_rate_rms(T_LOG, u, T) == pytest.approx(0.05, rel=1e-12)


def test_only_steps_in_the_last_fifth_count():
    early = np.where(T_LOG[:, None] >= 2.0, [0.1, 0.05], 0.0)  # a step at t = 2 s
    assert command_rate_rms(T_LOG, early, T) == 0.0
    late = np.where(UPDATE[:, None] >= 350, [0.1, 0.0], 0.0)  # one step, at t = 17.5 s
    assert command_rate_rms(T_LOG, late, T) == pytest.approx(0.1 / T / math.sqrt(80),
                                                             rel=1e-12)


def test_command_rate_edge_cases_and_compute_metrics():
    assert math.isnan(command_rate_rms([0.0], [[0.1, 0.0]], T))
    # Shorter than one period: no sample has one T before it.
    assert math.isnan(command_rate_rms(T_LOG[:20], np.zeros((20, 2)), T))
    with pytest.raises(ValueError, match="period"):
        command_rate_rms(T_LOG, np.zeros((N, 2)), 0.0)
    p = np.zeros((N, 2))
    u = np.where(UPDATE[:, None] >= 350, [0.1, 0.0], 0.0)
    m = compute_metrics(T_LOG, p, [0.0, 0.0], u=u, command_period=T)
    assert m.steady_command_rate_rms == pytest.approx(0.1 / T / math.sqrt(80), rel=1e-12)
    assert math.isnan(compute_metrics(T_LOG, p, [0.0, 0.0]).steady_command_rate_rms)
    with pytest.raises(ValueError, match="u has"):
        compute_metrics(T_LOG, p, [0.0, 0.0], u=u[:-1], command_period=T)


def test_episode_summary_and_goal_segments_carry_the_command_rate():
    """On a synthetic log: the MPC period comes from the log's scenario, each goal segment
    gets its own window, the summary the last one's."""
    from dart_drake.episode import EpisodeLog, episode_summary
    from dart_drake.scenario import DumpScenario, LoadScenario
    scenario = LoadScenario("default")
    assert scenario.mpc.resolved_period() == T
    half = N // 2  # the goal changes at t = 10 s
    goals = np.where(np.arange(N)[:, None] < half, [0.1, 0.0], [0.0, 0.1])
    k = np.arange(UPDATE[-1] + 1)
    sign = np.where((k // 2) % 2 == 0, 1.0, -1.0)
    # First segment: still (its last fifth, t in [8, 10), is updates 160..199); second:
    # the alternating command.
    roll = np.where(k < 200, 0.0, 0.05 * sign)
    u = _held(np.stack([roll, np.zeros_like(roll)], axis=1))
    X = np.zeros((N, 8))
    X[:, :2] = goals
    log = EpisodeLog(t=T_LOG, object_state=X, goal=goals[-1], u=u, tilt=np.zeros((N, 2)),
                     tau=np.zeros((N, 0)), mpc_status=np.zeros((N, 5)),
                     parameters=np.zeros((N, 3)), status="ok", reason="", method="pmpc",
                     station="gimbal", wall_time_s=1.0, scenario_yaml=DumpScenario(scenario),
                     goals=goals)
    summary = episode_summary(log)
    first, second = summary["goal_segments"]
    assert first["steady_command_rate_rms"] == 0.0
    assert second["steady_command_rate_rms"] == pytest.approx(math.sqrt(2), rel=1e-12)
    assert summary["steady_command_rate_rms"] == second["steady_command_rate_rms"]
    # Without a scenario the period is unknown: not reported (JSON null), not guessed.
    assert episode_summary(dc_replace(log, scenario_yaml=""))["steady_command_rate_rms"] \
        is None
