"""DualArmImpedanceQp: the system alone (fixed inputs, one discrete update), then the
dual-arm station closed around it."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from dart_drake.scenario import Scenario
from dart_drake.station import (
    X_TG,
    MakeControllerPlant,
    MakeTrayStationWithInfo,
    SolveInitialArmPositions,
    X_WT_nominal,
)
from dart_drake.systems import mpc
from dart_drake.systems.impedance_qp import (
    STATUS_FALLBACK,
    STATUS_FIELDS,
    STATUS_OK,
    STATUS_SAFE,
    DualArmImpedanceQp,
    RotationVector,
    TiltAngularKinematics,
    TiltRotation,
)
from dart_drake.systems.tilt_reference import TiltShaper

EFFORT = np.tile([50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0], 2)
ARMS = (("left", "left_arm", slice(0, 7)), ("right", "right_arm", slice(7, 14)))


# --------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def setup():
    """(scenario, controller plant, q0) shared by the unit tests (IK runs once)."""
    scenario = Scenario()
    plant = MakeControllerPlant(scenario)
    return scenario, plant, SolveInitialArmPositions(scenario)


def _make(setup, **config_fields):
    scenario, plant, q0 = setup
    config = dc.replace(scenario.impedance_qp, **config_fields)
    dut = DualArmImpedanceQp(
        plant, config, X_WT_nominal=X_WT_nominal(scenario),
        X_TG_left=X_TG(scenario, "left"), X_TG_right=X_TG(scenario, "right"),
        q_nominal=q0, shaper_config=scenario.tilt_shaper)
    return dut, dut.CreateDefaultContext()


def _step(dut, context, x, u):
    """Fixes the inputs, applies one periodic update to `context`; returns its outputs."""
    dut.GetInputPort("arms_state").FixValue(context, np.asarray(x, dtype=float))
    dut.GetInputPort("tilt_command").FixValue(context, np.asarray(u, dtype=float))
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    return tuple(np.array(dut.GetOutputPort(name).Eval(context))
                 for name in ("joint_torques", "status", "tilt_reference"))


def _grasp_pose_errors(plant, context, scenario):
    """Per arm, [rotation vector of R_ref R^T; p_ref - p] of the grasp frame."""
    errors = []
    for side, name, _ in ARMS:
        frame = plant.GetFrameByName("grasp", plant.GetModelInstanceByName(name))
        X_WG = frame.CalcPoseInWorld(context)
        X_ref = X_WT_nominal(scenario) @ X_TG(scenario, side)
        errors.append(np.concatenate([
            RotationVector(X_ref.rotation().matrix() @ X_WG.rotation().matrix().T),
            X_ref.translation() - X_WG.translation()]))
    return errors


def _grasp_jacobians(plant, context):
    J = []
    for _, name, cols in ARMS:
        frame = plant.GetFrameByName("grasp", plant.GetModelInstanceByName(name))
        J.append(plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(),
            plant.world_frame())[:, cols])
    return J


def _on_target(setup):
    """q0 refined by Gauss-Newton until both grasps sit on their references (the IK
    leaves ~1e-5 rad of orientation error, which the QP rightly acts on)."""
    scenario, plant, q0 = setup
    context = plant.CreateDefaultContext()
    q = q0.copy()
    for _ in range(5):
        plant.SetPositions(context, q)
        for (_, _, cols), J, e in zip(ARMS, _grasp_jacobians(plant, context),
                                      _grasp_pose_errors(plant, context, scenario)):
            q[cols] += np.linalg.pinv(J) @ e
    plant.SetPositions(context, q)
    assert max(np.abs(e).max() for e in _grasp_pose_errors(plant, context, scenario)) < 1e-12
    return q


def _gravity(plant, q):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return -plant.CalcGravityGeneralizedForces(context)


# --------------------------------------------------------------------------- the system
def test_ports_and_period(setup):
    dut, _ = _make(setup)
    assert {(dut.get_input_port(i).get_name(), dut.get_input_port(i).size())
            for i in range(dut.num_input_ports())} == {("arms_state", 28),
                                                        ("tilt_command", 2)}
    assert {(dut.get_output_port(i).get_name(), dut.get_output_port(i).size())
            for i in range(dut.num_output_ports())} == {
        ("joint_torques", 14), ("status", 4), ("tilt_reference", 4)}
    attribute = dut.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attribute.period_sec() == 0.002 and attribute.offset_sec() == 0.0


def test_at_rest_on_target_outputs_exactly_gravity_compensation(setup):
    _, plant, _ = setup
    q = _on_target(setup)
    dut, context = _make(setup)
    tau, status, tilt = _step(dut, context, np.concatenate([q, np.zeros(14)]), [0, 0])
    g = _gravity(plant, q)  # Arms plus each arm's tray half.
    assert np.linalg.norm(tau - g) <= 1e-6 * np.linalg.norm(g), tau - g
    np.testing.assert_array_equal(status[[0, 2, 3]], [0, 0, 1])
    assert status[1] > 0  # The solve's wall time, ms.
    np.testing.assert_array_equal(tilt, np.zeros(4))


def test_default_torques_and_initialization_are_gravity_compensation(setup):
    _, plant, q0 = setup
    dut, context = _make(setup)
    # Before any event: the state's default value, gravity compensation at q_nominal.
    np.testing.assert_allclose(dut.GetOutputPort("joint_torques").Eval(context),
                               _gravity(plant, q0), rtol=0, atol=1e-12)
    # The initialization event re-evaluates it at the measured pose.
    q = q0 + 0.05
    dut.GetInputPort("arms_state").FixValue(context, np.concatenate([q, np.ones(14)]))
    dut.GetInputPort("tilt_command").FixValue(context, [0.1, 0.0])
    simulator = Simulator(dut, context)
    simulator.Initialize()  # Runs initialization events only (no step at t = 0 yet).
    np.testing.assert_allclose(dut.GetOutputPort("joint_torques").Eval(context),
                               _gravity(plant, q), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(dut.GetOutputPort("status").Eval(context), np.zeros(4))


def test_torques_are_the_inverse_dynamics_of_the_qp_accelerations(setup):
    _, plant, q0 = setup
    dut, context = _make(setup)
    rng = np.random.default_rng(4)
    x = np.concatenate([q0 + rng.normal(0, 0.002, 14), rng.normal(0, 0.05, 14)])
    tau, status, _ = _step(dut, context, x, [0.0, 0.0])
    assert status[0] == 0 and np.all(np.abs(tau) < 0.9 * EFFORT)  # Not clipped.
    qdd = context.get_discrete_state(4).value()  # The stored QP solution (warm start).
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, x)
    damping = np.array([plant.get_joint(j).default_damping() for j in plant.GetJointIndices()
                        if plant.get_joint(j).num_velocities() == 1])
    np.testing.assert_allclose(damping, np.tile([10, 10, 5, 5, 5, 2, 2], 2))
    expected = (plant.CalcMassMatrix(plant_context) @ qdd + plant.CalcBiasTerm(plant_context)
                - plant.CalcGravityGeneralizedForces(plant_context) + damping * x[14:])
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-9)


def test_torques_stay_within_effort_limits_for_random_states_and_big_steps(setup):
    _, plant, q0 = setup
    dut, _ = _make(setup)
    rng = np.random.default_rng(7)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    saturated = 0
    for _ in range(60):
        context = dut.CreateDefaultContext()
        q = np.clip(q0 + rng.uniform(-0.5, 0.5, 14), lower, upper)
        v = rng.uniform(-3.0, 3.0, 14)
        tau, status, _ = _step(dut, context, np.concatenate([q, v]),
                               rng.uniform(-1.0, 1.0, 2))
        assert status[0] == 0  # The QP is feasible for every finite state.
        assert np.all(np.abs(tau) <= EFFORT + 1e-9), np.abs(tau) / EFFORT
        saturated += np.any(np.abs(tau) >= 0.95 * EFFORT - 1e-6)
    assert saturated > 10  # The steps were big enough to reach the torque rows.


def _task_accelerations_at_rest(setup, q):
    """Per arm (A = J qdd, e): the grasp spatial acceleration the system's torques cause
    at rest at q (qdd recovered independently, M qdd = tau - h) and the pose error."""
    scenario, plant, _ = setup
    dut, context = _make(setup)
    tau, status, _ = _step(dut, context, np.concatenate([q, np.zeros(14)]), [0, 0])
    assert status[0] == 0
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    M = plant.CalcMassMatrix(plant_context)
    qdd = np.linalg.solve(M, tau + plant.CalcGravityGeneralizedForces(plant_context))
    return [(J @ qdd[cols], e) for (_, _, cols), J, e in zip(
        ARMS, _grasp_jacobians(plant, plant_context),
        _grasp_pose_errors(plant, plant_context, scenario))]  # Jdot v = 0 at rest.


def _displaced(setup, q_ref, V):
    """q_ref moved so that each grasp moves by the small spatial displacement V(side)."""
    _, plant, _ = setup
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_ref)
    q = q_ref.copy()
    for (side, _, cols), J in zip(ARMS, _grasp_jacobians(plant, context)):
        q[cols] += np.linalg.pinv(J) @ V(side)
    return q


def _cosine(a, b):
    return a @ b / np.linalg.norm(a) / np.linalg.norm(b)


def test_rigid_tray_displacements_are_accelerated_straight_back(setup):
    scenario, _, _ = setup
    q_ref = _on_target(setup)
    for dp in ([0.004, 0, 0], [0, -0.004, 0], [0, 0, 0.004]):
        q = _displaced(setup, q_ref, lambda side: np.concatenate([np.zeros(3), dp]))
        for A, e in _task_accelerations_at_rest(setup, q):
            # The displacement is -e; the translational acceleration opposes it.
            assert A[3:] @ -e[3:] < 0
            assert _cosine(A[3:], e[3:]) > 0.9, (dp, A, e)
    for w in ([0, 0.01, 0], [0, 0, -0.01]):  # Pitch and yaw of the tray about its CoM.
        q = _displaced(setup, q_ref, lambda side: np.concatenate(
            [w, np.cross(w, X_TG(scenario, side).translation())]))
        for A, e in _task_accelerations_at_rest(setup, q):
            assert A[:3] @ -e[:3] < 0 and A[3:] @ -e[3:] < 0
            assert _cosine(A[:3], e[:3]) > 0.9 and _cosine(A[3:], e[3:]) > 0.9, (w, A, e)


def test_any_pose_error_is_accelerated_back_in_the_stiffness_metric(setup):
    scenario, _, _ = setup
    q_ref = _on_target(setup)
    K = np.concatenate([np.full(3, scenario.impedance_qp.rotational_stiffness),
                        np.full(3, scenario.impedance_qp.translational_stiffness)])
    rng = np.random.default_rng(3)
    for trial in range(5):
        # Joint noise: the two grasps' errors are no longer those of one rigid tray.
        for A, e in _task_accelerations_at_rest(setup, q_ref + rng.normal(0, 0.01, 14)):
            # Ideally A = Lambda^-1 K e, so A . K e = F Lambda^-1 F > 0: the acceleration
            # points back toward the reference, measured in the impedance's own metric.
            assert A @ (K * e) > 0, (trial, A, e)
            assert _cosine(A[3:], e[3:]) > 0, (trial, A, e)


def test_a_tilt_step_is_shaped_by_the_tilt_shaper(setup):
    scenario, _, q0 = setup
    dut, context = _make(setup)
    shaper = TiltShaper(scenario.tilt_shaper, scenario.impedance_qp.period)
    u = np.array([0.3, -0.2])
    theta, rate = np.zeros(2), np.zeros(2)
    for _ in range(3):
        _, status, tilt = _step(dut, context, np.concatenate([q0, np.zeros(14)]), u)
        theta, rate, _ = shaper.step(theta, rate, u)
        np.testing.assert_array_equal(tilt, np.concatenate([theta, rate]))
        assert status[0] == 0
    assert 0 < theta[0] < 0.3 and -0.2 < theta[1] < 0  # Shaped, not the raw step.


def test_status_codes_and_fields_are_the_mpcs_for_the_like_fallback():
    # 1: the previous plan or reference is kept; 2: a safe command replaces the controller's.
    assert (STATUS_OK, STATUS_FALLBACK, STATUS_SAFE) == (
        mpc.STATUS_OK, mpc.STATUS_FALLBACK, mpc.STATUS_SAFE) == (0, 1, 2)
    assert STATUS_FIELDS[:2] == mpc.STATUS_FIELDS[:2] == ("status_code", "solve_time_ms")


def test_non_finite_state_holds_gravity_and_counts_failures(setup):
    _, plant, q0 = setup
    dut, context = _make(setup)
    x = np.concatenate([q0 + 0.02, np.zeros(14)])
    x_bad_v = x.copy()
    x_bad_v[20] = np.nan
    tau, status, _ = _step(dut, context, x_bad_v, [0, 0])
    np.testing.assert_allclose(tau, _gravity(plant, q0 + 0.02), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(status[[0, 2, 3]], [STATUS_SAFE, 1, 1])
    x_bad_q = x.copy()
    x_bad_q[3] = np.inf
    tau, status, _ = _step(dut, context, x_bad_q, [0, 0])
    np.testing.assert_allclose(tau, _gravity(plant, q0), rtol=0, atol=1e-12)  # q_nominal
    np.testing.assert_array_equal(status[[0, 2, 3]], [STATUS_SAFE, 2, 2])
    tau, status, _ = _step(dut, context, x, [0, 0])
    np.testing.assert_array_equal(status[[0, 2, 3]], [STATUS_OK, 2, 3])
    assert np.abs(tau - _gravity(plant, q0 + 0.02)).max() > 0.1  # Controlling again.


def test_non_finite_command_holds_the_reference_and_keeps_controlling(setup):
    _, _, q0 = setup
    dut, context = _make(setup)
    x = np.concatenate([q0, np.zeros(14)])
    _step(dut, context, x, [0.2, 0.1])
    _, _, tilt = _step(dut, context, x, [0.2, 0.1])
    _, status, tilt_held = _step(dut, context, x, [np.nan, 0.1])
    assert status[0] == STATUS_FALLBACK and status[2] == 1
    # The reference keeps its angle and coasts down from its rate, as for u = theta.
    np.testing.assert_array_less(np.abs(tilt_held[2:]), np.abs(tilt[2:]) + 1e-12)
    assert np.all(np.isfinite(dut.GetOutputPort("joint_torques").Eval(context)))


def test_joint_driven_into_its_limit_is_braked_and_the_qp_stays_feasible(setup):
    scenario, plant, q0 = setup
    dut, context = _make(setup)
    q, v = q0.copy(), np.zeros(14)
    # Left joint 4 (index 3) 1 mrad inside its upper bound less the margin, moving up at
    # 2 rad/s: stopping within one step would need ~1e6 rad/s^2.
    upper = plant.GetPositionUpperLimits()[3] - scenario.impedance_qp.position_margin
    q[3], v[3] = upper - 1e-3, 2.0
    tau, status, _ = _step(dut, context, np.concatenate([q, v]), [0, 0])
    assert status[0] == 0
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, np.concatenate([q, v]))
    M = plant.CalcMassMatrix(plant_context)
    damping = np.tile([10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 2.0], 2)  # The URDF's.
    h = (plant.CalcBiasTerm(plant_context) - plant.CalcGravityGeneralizedForces(plant_context)
         + damping * v)
    qdd = np.linalg.solve(M, tau - h)
    assert qdd[3] < -100.0  # Braking hard ...
    assert np.any(np.abs(tau[:7]) >= 0.95 * EFFORT[:7] - 1e-4)  # ... at the torque rows,
    assert np.all(np.abs(tau) <= 0.95 * EFFORT + 1e-4)  # ... and within them (OSQP tol).


def test_clarabel_and_osqp_agree(setup):
    _, _, q0 = setup
    rng = np.random.default_rng(11)
    x = np.concatenate([q0 + rng.normal(0, 0.01, 14), rng.normal(0, 0.1, 14)])
    taus = []
    for solver in ("osqp", "clarabel"):
        dut, context = _make(setup, solver=solver)
        tau, status, _ = _step(dut, context, x, [0.1, -0.1])
        assert status[0] == 0
        taus.append(tau)
    np.testing.assert_allclose(taus[0], taus[1], rtol=0, atol=1e-3)


def test_invalid_arguments_are_rejected(setup):
    with pytest.raises(ValueError, match="solver"):
        _make(setup, solver="snopt")
    with pytest.raises(ValueError, match="torque_margin"):
        _make(setup, torque_margin=1.5)
    scenario, plant, q0 = setup
    with pytest.raises(ValueError, match="q_nominal"):
        DualArmImpedanceQp(plant, scenario.impedance_qp, X_WT_nominal=X_WT_nominal(scenario),
                           X_TG_left=X_TG(scenario, "left"),
                           X_TG_right=X_TG(scenario, "right"), q_nominal=q0[:7],
                           shaper_config=scenario.tilt_shaper)


# --------------------------------------------------------------------------- kinematics
def test_tilt_rotation_and_its_angular_kinematics_match_finite_differences():
    rng = np.random.default_rng(5)
    dt = 1e-6
    for _ in range(5):
        theta, rate, accel = rng.normal(0, 0.3, 2), rng.normal(0, 1, 2), rng.normal(0, 5, 2)
        R = TiltRotation(*theta)
        np.testing.assert_allclose(
            R, RollPitchYaw(theta[0], theta[1], 0.0).ToRotationMatrix().matrix(), atol=1e-15)

        def w_at(t):  # Angular velocity from R_dot R^T along theta(t).
            th, th_dot = theta + rate * t + 0.5 * accel * t**2, rate + accel * t
            R_dot = (TiltRotation(*(th + th_dot * dt)) - TiltRotation(*(th - th_dot * dt))) / (
                2 * dt)
            W = R_dot @ TiltRotation(*th).T
            return np.array([W[2, 1], W[0, 2], W[1, 0]])

        w, alpha = TiltAngularKinematics(theta, rate, accel)
        np.testing.assert_allclose(w, w_at(0.0), atol=1e-7)
        np.testing.assert_allclose(alpha, (w_at(1e-4) - w_at(-1e-4)) / 2e-4, atol=1e-5)


def test_rotation_vector_inverts_the_exponential():
    rng = np.random.default_rng(2)
    for angle in (0.0, 1e-8, 0.3, 2.0, np.pi - 1e-4):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = RotationMatrix(AngleAxis(angle, axis)).matrix()
        np.testing.assert_allclose(RotationVector(R), angle * axis, atol=1e-9)


def test_grasp_references_are_consistent_with_the_tilted_tray(setup):
    scenario, _, _ = setup
    dut, _ = _make(setup)
    theta, rate, accel = np.array([0.2, -0.1]), np.array([0.5, 1.0]), np.array([3.0, -2.0])
    R, p, V, A = dut.GraspReferences(theta, rate, accel)
    X_WT = X_WT_nominal(scenario) @ RigidTransform(RollPitchYaw(theta[0], theta[1], 0.0),
                                                   np.zeros(3))
    for i, side in enumerate(("left", "right")):
        X_WG = X_WT @ X_TG(scenario, side)
        np.testing.assert_allclose(R[i], X_WG.rotation().matrix(), atol=1e-14)
        np.testing.assert_allclose(p[i], X_WG.translation(), atol=1e-14)
    dt = 1e-6
    _, p_plus, V_plus, _ = dut.GraspReferences(theta + rate * dt, rate + accel * dt, accel)
    _, p_minus, V_minus, _ = dut.GraspReferences(theta - rate * dt, rate - accel * dt, accel)
    np.testing.assert_allclose(V[:, 3:], (p_plus - p_minus) / (2 * dt), atol=1e-7)
    np.testing.assert_allclose(A, (V_plus - V_minus) / (2 * dt), atol=1e-6)


# --------------------------------------------------------------------------- closed loop
def _run_station(scenario, breaks, commands, duration, sample=0.004):
    """Simulates the dual-arm station under a piecewise-constant tilt command.

    Returns a dict of sampled times, tray rpy and CoM, object position in the tray
    frame, weld gap, logged torques and statuses.
    """
    builder = DiagramBuilder()
    station, info = MakeTrayStationWithInfo(scenario)
    builder.AddSystem(station)
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        list(breaks) + [duration], np.array(list(commands) + [commands[-1]]).T)))
    builder.Connect(source.get_output_port(), station.GetInputPort("tilt_command"))
    torques = builder.AddSystem(VectorLogSink(14, publish_period=scenario.impedance_qp.period))
    builder.Connect(station.GetOutputPort("joint_torques"), torques.get_input_port())
    statuses = builder.AddSystem(VectorLogSink(4, publish_period=scenario.impedance_qp.period))
    builder.Connect(station.GetOutputPort("qp_status"), statuses.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant = info.plant
    context = plant.GetMyContextFromRoot(root)
    grasp_R = plant.GetFrameByName("grasp", info.arm_instances[1])
    tray_grasp_R = plant.GetFrameByName("grasp_right", info.tray_body.model_instance())
    simulator.Initialize()
    X_WT0 = plant.EvalBodyPoseInWorld(context, info.tray_body)
    log = {k: [] for k in ("t", "rpy", "p_WT", "p_TO", "gap", "q")}
    for t in np.arange(0.0, duration + 1e-9, sample):
        simulator.AdvanceTo(t)
        X_WT = plant.EvalBodyPoseInWorld(context, info.tray_body)
        X_WO = plant.EvalBodyPoseInWorld(context, info.object_body)
        log["t"].append(t)
        log["rpy"].append(RollPitchYaw(X_WT.rotation()).vector())
        log["p_WT"].append(X_WT.translation() - X_WT0.translation())
        log["p_TO"].append((X_WT.inverse() @ X_WO).translation())
        log["gap"].append(np.linalg.norm(
            plant.CalcRelativeTransform(context, grasp_R, tray_grasp_R).translation()))
        log["q"].append(np.concatenate([plant.GetPositions(context, instance)
                                        for instance in info.arm_instances]))
    log = {k: np.array(v) for k, v in log.items()}
    log["tau"] = torques.FindLog(root).data()
    log["status"] = statuses.FindLog(root).data()
    log["dot"] = station.GetGraphvizString(max_depth=1)
    log["q0"] = info.q0_arms
    return log


@pytest.fixture(scope="module")
def hold_log():
    return _run_station(Scenario(), [0.0], [[0.0, 0.0]], 5.0)


def test_station_holds_the_loaded_tray_level_for_5_s(hold_log):
    log = hold_log
    assert np.abs(log["rpy"]).max() < 1e-3  # rad
    assert np.linalg.norm(log["p_WT"], axis=1).max() < 1e-3  # m
    drift = np.linalg.norm(log["p_TO"] - log["p_TO"][0], axis=1)
    assert drift.max() < 1e-3  # The 1 kg cube stays put on the tray (m).
    assert log["gap"].max() < 1e-3
    assert np.all(log["status"][0] == 0) and log["status"][2, -1] == 0
    assert np.all(np.abs(log["tau"]) <= EFFORT[:, None])


def test_station_wires_the_qp(hold_log):
    dot = hold_log["dot"]
    assert "impedance_qp" in dot and "arms_state_mux" in dot and "torque_split" in dot


@pytest.fixture(scope="module")
def step_log():
    # Roll 0.2 rad at t = 0.5 s, then pitch 0.2 rad at t = 2.5 s (roll held).
    return _run_station(Scenario(), [0.0, 0.5, 2.5], [[0, 0], [0.2, 0], [0.2, 0.2]], 4.5)


@pytest.mark.parametrize("axis, t_step, t_end", [(0, 0.5, 2.5), (1, 2.5, 4.5)])
def test_station_reaches_roll_and_pitch_steps_within_half_a_second(step_log, axis, t_step,
                                                                    t_end):
    log = step_log
    window = (log["t"] >= t_step) & (log["t"] < t_end)
    t, y = log["t"][window], log["rpy"][window, axis]
    inside = np.abs(y - 0.2) <= 0.05 * 0.2
    assert inside.any() and t[np.argmax(inside)] - t_step < 0.5
    assert np.all(inside[t >= t_end - 1.0])  # And it stays there.
    # The 1 kg cube slides off during the roll (friction 0.1 < tan 0.2): it tilts the
    # tray by ~1e-2 rad on its way out, the only overshoot seen.
    assert (y.max() - 0.2) / 0.2 < 0.1


def test_station_steps_respect_torque_limits_and_the_weld(step_log):
    log = step_log
    assert np.all(np.abs(log["tau"]) <= EFFORT[:, None])
    assert log["gap"].max() < 1e-3
    assert np.all(log["status"][0] == 0)
    assert np.abs(log["rpy"][:, 2]).max() < 5e-3  # No yaw drift.


@pytest.mark.parametrize("integral_gain, max_tilt", [(0.0, 3e-2), (10.0, 1e-3)])
def test_integral_action_levels_an_off_centre_2_kg_object(integral_gain, max_tilt):
    """Without integral action the 2 kg object's moment about the grasp axis (resisted
    only by 2 x 50 N m/rad) tilts the tray by ~16 mrad; integral action removes it. In
    both cases the arms keep their posture (with the paper's Euclidean posture metric the
    load drives their self-motion into the joint limits within ~1.5 s)."""
    scenario = Scenario()
    scenario.object.mass = 2.0
    scenario.object.initial_position = [0.1, 0.08]
    scenario.impedance_qp.integral_gain = integral_gain
    log = _run_station(scenario, [0.0], [[0.0, 0.0]], 3.0)
    final_tilt = np.abs(log["rpy"][-1, :2]).max()
    assert final_tilt < max_tilt
    if integral_gain == 0:
        assert final_tilt > 1e-2  # The paper's gains alone do sag.
    assert np.abs(log["q"] - log["q0"]).max() < 0.05  # rad
    assert np.all(log["status"][0] == 0)
