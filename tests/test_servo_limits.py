"""The model's servo with the tilt shaper's limits (`ObjectTrayModel.with_servo_limits`)."""

import math

import numpy as np
import pytest

from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.controllers import MakeMpcModel, MakeMpcPlanModel
from dart_drake.dynamics.base import soft_saturation
from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.dynamics.residual import ResidualObjectTrayModel
from dart_drake.scenario import Scenario
from dart_drake.systems.tilt_reference import TiltShaper, TiltShaperConfig


def _state(roll=0.0, pitch=0.0, roll_rate=0.0, pitch_rate=0.0):
    return np.array([0.0, 0.0, 0.0, 0.0, roll, pitch, roll_rate, pitch_rate])


def _servo_rollout(model, commands, dt):
    """The model's tilt at the end of each MPC step (RK4 `discrete_step`) under
    piecewise-constant commands."""
    X, params, out = np.zeros(8), model.nominal_parameters(), []
    for u in commands:
        X = np.asarray(model.discrete_step(X, np.asarray(u, float), params, dt, "rk4"), float)
        out.append(X[4:6].copy())
    return np.array(out)


def _shaper_response(config, commands, dt, period=0.002):
    shaper = TiltShaper(config, period)
    theta, rate, out = np.zeros(2), np.zeros(2), []
    for u in commands:
        for _ in range(int(round(dt / period))):
            theta, rate, _ = shaper.step(theta, rate, np.asarray(u, float))
        out.append(theta.copy())
    return np.array(out)


def test_soft_saturation_is_linear_when_small_and_bounded_when_large():
    assert soft_saturation(0.1, 1.0) == pytest.approx(0.1, rel=1e-8)
    assert soft_saturation(-0.5, 1.0) == pytest.approx(-0.5 * (1 + 0.5**8) ** -0.125)
    assert soft_saturation(1.0, 1.0) == pytest.approx(2 ** -0.125)
    assert 0.99 < soft_saturation(3.0, 1.0) < 1.0
    assert soft_saturation(-300.0, 2.0) == pytest.approx(-2.0, rel=1e-12)


def test_without_limits_the_servo_is_the_linear_one_exactly():
    model = PhysicsObjectTrayModel(PhysicsModelConfig())
    assert math.isinf(model.servo_rate_limit) and math.isinf(model.servo_accel_limit)
    X = _state(roll=0.1, pitch=-0.05, roll_rate=0.3, pitch_rate=-0.2)
    u = np.array([0.25, 0.1])
    wn2, c = 25.0**2, 2 * 0.9 * 25.0
    expected = (wn2 * (0.25 - 0.1) - c * 0.3, wn2 * (0.1 + 0.05) + c * 0.2)
    assert model.tilt_acceleration(X, u) == expected


def test_limited_servo_matches_the_linear_one_for_small_moves():
    model = PhysicsObjectTrayModel(PhysicsModelConfig())
    limited = model.with_servo_limits(1.0, 40.0)
    X = _state(roll=0.1, roll_rate=0.05, pitch_rate=-0.05)
    u = np.array([0.103, -0.002])
    np.testing.assert_allclose(limited.tilt_acceleration(X, u), model.tilt_acceleration(X, u),
                               rtol=1e-3)


def test_limited_servo_saturates_at_the_rate_and_acceleration_limits():
    limited = PhysicsObjectTrayModel(PhysicsModelConfig()).with_servo_limits(1.0, 40.0)
    # A 0.4 rad step from rest: the linear servo starts at 625 * 0.4 = 250 rad/s^2.
    a = limited.tilt_acceleration(_state(), np.array([0.4, -0.4]))
    assert 0 < a[0] < 40.0 and -40.0 < a[1] < 0
    # Moving at the rate limit towards a far command: (almost) no further acceleration.
    a = limited.tilt_acceleration(_state(roll_rate=1.0), np.array([0.4, 0.0]))
    assert abs(a[0]) < 1.0
    # The model keeps the original's object law and parameters.
    assert limited.parameter_names() == PhysicsObjectTrayModel().parameter_names()
    assert limited.servo_rate_limit == 1.0 and limited.servo_accel_limit == 40.0


def test_limited_servo_predicts_the_shaper_where_the_linear_one_does_not():
    """A 0.35 rad step then a 0.15 rad step down at 0.4 s (a break-away pulse and its
    release), rolled out at the MPC's 0.05 s RK4 step: the shaper clips its rate at 1 rad/s,
    the linear servo expects ~2 rad/s."""
    dt = 0.05
    commands = [(0.35, -0.1)] * 8 + [(0.15, 0.0)] * 12
    shaper = _shaper_response(TiltShaperConfig(), commands, dt)
    model = PhysicsObjectTrayModel(PhysicsModelConfig())
    linear = np.abs(_servo_rollout(model, commands, dt) - shaper).max()
    limited = np.abs(_servo_rollout(model.with_servo_limits(1.0, 40.0), commands, dt)
                     - shaper).max()
    assert linear > 0.05, linear
    assert limited < 0.02, limited


def test_a_residual_model_limits_its_nominal_part_too():
    nominal = PhysicsObjectTrayModel(PhysicsModelConfig())
    residual = ResidualObjectTrayModel(nominal)
    limited = residual.with_servo_limits(1.0, 40.0)
    assert limited._nominal.servo_rate_limit == 1.0
    assert math.isinf(residual._nominal.servo_rate_limit)  # the original is untouched
    X, u = _state(), np.array([0.4, 0.0])
    params = residual.nominal_parameters()
    assert (limited.object_acceleration(X, u, params)
            != residual.object_acceleration(X, u, params))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_bad_limits_are_refused_naming_the_argument(bad):
    model = PhysicsObjectTrayModel(PhysicsModelConfig())
    with pytest.raises(ValueError, match="rate_limit"):
        model.with_servo_limits(bad, 40.0)
    with pytest.raises(ValueError, match="accel_limit"):
        model.with_servo_limits(1.0, bad)


def test_the_mpc_plans_with_the_shapers_limits_and_the_estimators_keep_the_linear_servo():
    scenario = Scenario(station="gimbal")
    scenario.tilt_shaper.rate_limit = 0.8
    model = MakeMpcModel(scenario, "rmpc")
    plan = MakeMpcPlanModel(scenario, model)
    assert (plan.servo_rate_limit, plan.servo_accel_limit) == (0.8, 40.0)
    assert math.isinf(model.servo_rate_limit)
    scenario.model.servo_limits = False
    assert MakeMpcPlanModel(scenario, model) is model
    scenario.model.servo_limits = True
    diagram = MakeClosedLoop(scenario, "rmpc").diagram
    mpc = diagram.GetSubsystemByName("mpc")
    assert mpc.model.servo_rate_limit == 0.8
    assert math.isinf(diagram.GetSubsystemByName("rls").model.servo_rate_limit)
