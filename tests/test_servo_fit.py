"""The tilt-response fit, and the gimbal station matching the dual-arm station's response."""

import dataclasses as dc

import numpy as np
import pytest

from dart_drake.evaluation.servo_fit import (
    command_at,
    fit_second_order,
    measure_tilt_step,
    second_order_step,
    servo_model_errors,
)
from dart_drake.scenario import LoadScenario


@pytest.mark.parametrize("wn, zeta", [(20.0, 0.7), (12.0, 1.0), (30.0, 1.4)])
def test_fit_recovers_a_known_second_order_response(wn, zeta):
    t = np.arange(0, 1.0, 0.002)
    y = second_order_step(t, wn, zeta, 0.1, t0=0.1)
    fit_wn, fit_zeta, rms = fit_second_order(t, y, 0.1, t0=0.1)
    assert fit_wn == pytest.approx(wn, rel=0.02)
    assert fit_zeta == pytest.approx(zeta, rel=0.03)
    assert rms < 2e-4


def test_second_order_step_closed_forms():
    t = np.array([0.0, 0.1, 1e3])
    np.testing.assert_allclose(second_order_step(t, 10.0, 1.0), [0, 1 - 2 * np.exp(-1), 1])
    # Underdamped: the peak overshoot is exp(-pi zeta / sqrt(1 - zeta^2)).
    tt = np.linspace(0, 2, 20001)
    y = second_order_step(tt, 10.0, 0.5)
    assert y.max() - 1 == pytest.approx(np.exp(-np.pi * 0.5 / np.sqrt(0.75)), rel=1e-4)


@pytest.mark.parametrize("axis", [0, 1])
def test_gimbal_tilts_like_the_dual_arm_station(axis):
    base = LoadScenario("default")
    t, y_arms = measure_tilt_step(dc.replace(base, station="dual_arm"), axis, seconds=0.6)
    _, y_gimbal = measure_tilt_step(dc.replace(base, station="gimbal"), axis, seconds=0.6)
    assert np.sqrt(np.mean((y_arms - y_gimbal) ** 2)) < 2e-3  # rad, on a 0.1 rad step
    assert abs(y_arms[-1] - 0.1) < 2e-3 and abs(y_gimbal[-1] - 0.1) < 2e-3


def test_the_limited_servo_model_predicts_a_clipped_pulse_on_the_station():
    """A 0.35 rad pulse then 0.15 rad (the shaper clips its rate at 1 rad/s): the MPC's servo
    with the shaper's limits stays within 30 mrad of the gimbal's tilt; the linear one is
    off by more than 0.1 rad."""
    errors = servo_model_errors(dc.replace(LoadScenario("default"), station="gimbal"), 0)
    assert errors["limited"] < 0.03, errors
    assert errors["linear"] > 0.1, errors


def test_command_at_holds_each_row_from_its_time():
    schedule = ((0.1, 0.35), (0.5, 0.15))
    assert [command_at(schedule, t) for t in (0.0, 0.1, 0.49, 0.5, 9.0)] == [
        0.0, 0.35, 0.35, 0.15, 0.15]
