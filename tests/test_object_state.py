"""ObjectStateEstimator alone: fixed inputs, exact expectations."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity

from dart_drake.systems.object_state import (
    ObjectStateEstimator,
    ObjectStateEstimatorConfig,
    object_state_in_tray,
)


def _fix(dut, context, X_WT, V_WT, X_WO, V_WO):
    dut.GetInputPort("tray_pose").FixValue(context, X_WT)
    dut.GetInputPort("tray_spatial_velocity").FixValue(context, V_WT)
    dut.GetInputPort("object_pose").FixValue(context, X_WO)
    dut.GetInputPort("object_spatial_velocity").FixValue(context, V_WO)


def test_level_tray_state_is_the_relative_position_and_velocity():
    X_WT = RigidTransform([0.0, 0.0, 0.35])
    X_WO = RigidTransform([0.03, -0.02, 0.38])
    x = object_state_in_tray(X_WT, SpatialVelocity(np.zeros(6)), X_WO,
                             SpatialVelocity([0, 0, 0, 0.1, 0.2, 0]))
    np.testing.assert_allclose(x, [0.03, -0.02, 0.1, 0.2, 0, 0, 0, 0], atol=1e-15)


def test_tilted_rotating_tray():
    roll, pitch = 0.1, -0.2
    X_WT = RigidTransform(RollPitchYaw(roll, pitch, 0), [0.0, 0.0, 0.35])
    p_TO = np.array([0.05, 0.02, 0.03])
    X_WO = X_WT @ RigidTransform(p_TO)
    roll_rate, pitch_rate = 0.3, 0.4
    rpy = RollPitchYaw(roll, pitch, 0)
    # omega for RollPitchYaw(roll, pitch, 0): pitch_rate * y_W + roll_rate * Ry(pitch) x_W.
    w = rpy.CalcAngularVelocityInParentFromRpyDt([roll_rate, pitch_rate, 0.0])
    np.testing.assert_allclose(
        w, pitch_rate * np.array([0, 1, 0])
        + roll_rate * np.array([np.cos(pitch), 0, -np.sin(pitch)]), atol=1e-15)
    # The object moves relative to the tray with v_TO = (0.1, -0.05, 0) (in T).
    v_rel_W = X_WT.rotation() @ np.array([0.1, -0.05, 0.0])
    v_WO = v_rel_W + np.cross(w, X_WT.rotation() @ p_TO)
    x = object_state_in_tray(X_WT, SpatialVelocity(w, np.zeros(3)), X_WO,
                             SpatialVelocity(np.zeros(3), v_WO))
    np.testing.assert_allclose(x, [0.05, 0.02, 0.1, -0.05, roll, pitch, roll_rate,
                                   pitch_rate], atol=1e-12)


def _run(dut, steps, inputs):
    context = dut.CreateDefaultContext()
    _fix(dut, context, *inputs)
    dut.ExecuteInitializationEvents(context)
    outputs = [dut.GetOutputPort("object_state").Eval(context).copy()]
    for _ in range(steps):
        state = dut.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(state.value())
        outputs.append(dut.GetOutputPort("object_state").Eval(context).copy())
    return context, outputs


def test_system_samples_and_delays():
    dut = ObjectStateEstimator(ObjectStateEstimatorConfig(delay_steps=2))
    assert [dut.get_input_port(i).get_name() for i in range(4)] == [
        "tray_pose", "tray_spatial_velocity", "object_pose", "object_spatial_velocity"]
    assert dut.GetOutputPort("object_state").size() == 8
    X_WT = RigidTransform([0, 0, 0.35])
    zero = SpatialVelocity(np.zeros(6))
    context = dut.CreateDefaultContext()
    _fix(dut, context, X_WT, zero, RigidTransform([0.01, 0, 0.38]), zero)
    dut.ExecuteInitializationEvents(context)
    port = dut.GetOutputPort("object_state")
    assert port.Eval(context)[0] == pytest.approx(0.01)
    history = []
    for x in [0.02, 0.03, 0.04, 0.05]:
        dut.GetInputPort("object_pose").FixValue(context, RigidTransform([x, 0, 0.38]))
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).value())
        history.append(port.Eval(context)[0])
    # Two samples of delay: the initial 0.01 fills the buffer, then 0.02, 0.03 emerge.
    np.testing.assert_allclose(history, [0.01, 0.01, 0.02, 0.03], atol=1e-15)


def test_the_tray_velocity_is_sampled_and_delayed_with_the_state():
    """``tray_velocity`` is V_WT's translational part of the same sample as
    ``object_state``, behind by the same delay, with no noise added."""
    dut = ObjectStateEstimator(ObjectStateEstimatorConfig(delay_steps=1, velocity_noise=0.1))
    assert dut.GetOutputPort("tray_velocity").size() == 3
    X_WT = RigidTransform([0, 0, 0.35])
    context = dut.CreateDefaultContext()
    _fix(dut, context, X_WT, SpatialVelocity([0, 0, 0, 0.1, 0.0, 0.0]),
         RigidTransform([0.01, 0, 0.38]), SpatialVelocity(np.zeros(6)))
    dut.ExecuteInitializationEvents(context)
    port = dut.GetOutputPort("tray_velocity")
    np.testing.assert_array_equal(port.Eval(context), [0.1, 0.0, 0.0])
    history = []
    for vz in [0.2, 0.3, 0.4]:
        dut.GetInputPort("tray_spatial_velocity").FixValue(
            context, SpatialVelocity([0.5, 0, 0, 0.1, -0.2, vz]))
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).value())
        history.append(port.Eval(context).copy())
    np.testing.assert_array_equal(history, [[0.1, 0.0, 0.0], [0.1, -0.2, 0.2],
                                            [0.1, -0.2, 0.3]])


def test_noise_is_deterministic_per_seed_and_has_the_set_scale():
    zero = SpatialVelocity(np.zeros(6))
    inputs = (RigidTransform([0, 0, 0.35]), zero, RigidTransform([0, 0, 0.38]), zero)
    config = ObjectStateEstimatorConfig(position_noise=1e-3, seed=3)
    _, a = _run(ObjectStateEstimator(config), 400, inputs)
    _, b = _run(ObjectStateEstimator(config), 400, inputs)
    np.testing.assert_array_equal(np.array(a), np.array(b))
    std = np.array(a)[1:, :2].std()
    assert 0.8e-3 < std < 1.2e-3
    np.testing.assert_array_equal(np.array(a)[:, 2:], 0.0)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="delay_steps"):
        ObjectStateEstimator(ObjectStateEstimatorConfig(delay_steps=-1))
    with pytest.raises(ValueError, match="period"):
        ObjectStateEstimator(ObjectStateEstimatorConfig(period=0.0))
