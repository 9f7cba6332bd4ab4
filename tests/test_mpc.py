"""Tests of dart_drake.systems.mpc: the program, closed-loop convergence and the LeafSystem."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.symbolic import Expression, Variable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from dart_drake.dynamics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.systems.mpc import (
    STATUS_FALLBACK,
    STATUS_FIELDS,
    STATUS_OK,
    STATUS_SAFE,
    TRANSITION_DESCRIPTION,
    TrayTiltMpc,
    TrayTiltMpcConfig,
    _BatchedTransitions,
)

GOAL = np.array([0.1, 0.0])


def make_model(shape="cube", **kwargs):
    return PhysicsObjectTrayModel(PhysicsModelConfig(shape=shape, mass=1.0, friction=0.1, **kwargs))


def config_for_tests(**kwargs) -> TrayTiltMpcConfig:
    """The default config with generous Ipopt time caps: a solve that hits a CPU-time cap
    on a loaded machine would make results depend on the load (iteration counts do not)."""
    kwargs.setdefault("ipopt_max_cpu_time", 3.0)
    kwargs.setdefault("ipopt_max_cpu_time_cold", 6.0)
    return TrayTiltMpcConfig(**kwargs)


@pytest.fixture(scope="module")
def cube_mpc():
    return TrayTiltMpc(make_model("cube"), config_for_tests())


class ObjectTrayPlant(LeafSystem):
    """The model itself as a plant: integrates it with RK4 under the held tilt command.

    Input ``tilt_command`` (2); output ``object_state`` (8), the held discrete state.
    """

    def __init__(self, model, time_step=0.005, X0=None):
        super().__init__()
        self._model = model
        self._dt = time_step
        self._u = self.DeclareVectorInputPort("tilt_command", 2)
        index = self.DeclareDiscreteState(np.zeros(8) if X0 is None else np.asarray(X0, float))
        self.DeclareStateOutputPort("object_state", index)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=time_step, offset_sec=0.0,
                                                update=self._step)

    def _step(self, context, discrete_state):
        X = context.get_discrete_state_vector().get_value()
        u = self._u.Eval(context)
        discrete_state.set_value(
            self._model.discrete_step(X, u, self._model.nominal_parameters(), self._dt))


class TestConfig:
    @pytest.mark.parametrize("field, value", [
        ("horizon", 0), ("time_step", 0.0), ("u_max", -0.1), ("Qp", -1.0), ("v_max", math.nan),
        ("integrator", "euler"), ("max_consecutive_failures", 0), ("period", -0.1),
        ("ipopt_tol", 0.0), ("transcription", "lifted"), ("position_limit", [0.1]),
        ("position_limit", [0.1, -0.1]), ("edge_margin", -0.01),
        ("position_limit_penalty", math.inf),
    ])
    def test_validation_names_the_field(self, field, value):
        config = TrayTiltMpcConfig()
        setattr(config, field, value)
        with pytest.raises(ValueError, match=f"TrayTiltMpcConfig.{field}"):
            config.validate()

    def test_unstable_semi_implicit_step_is_rejected(self):
        with pytest.raises(ValueError, match="time_step"):
            TrayTiltMpc(make_model(), TrayTiltMpcConfig(integrator="semi_implicit_euler",
                                                        time_step=0.05))

    def test_paper_preset_and_yaml(self):
        paper = TrayTiltMpcConfig.paper()
        assert (paper.time_step, paper.horizon, paper.Qp, paper.Qv, paper.QR_u, paper.QR_du,
                paper.u_max) == (0.002, 20, 250.0, 2.0, 0.2, 0.2, 0.6)
        config = yaml_load_typed(schema=TrayTiltMpcConfig,
                                 data="horizon: 12\nipopt_extra_options: {print_level: '0'}\n")
        assert config.horizon == 12 and config.ipopt_extra_options == {"print_level": "0"}
        assert yaml_load_typed(schema=TrayTiltMpcConfig, data=yaml_dump_typed(config)) == config
        assert config.resolved_period() == config.time_step

    def test_scenario_presets(self):
        from dart_drake.scenario import LoadScenario
        assert LoadScenario("paper").mpc == TrayTiltMpcConfig.paper()
        assert LoadScenario("default").mpc == TrayTiltMpcConfig()


class TestSolve:
    def test_first_plan_from_rest(self, cube_mpc):
        mpc, model = cube_mpc, cube_mpc.model
        c = mpc.config
        X0 = np.zeros(8)
        sol = mpc.solve(X0, GOAL)
        assert sol.success, sol.solver_status
        assert sol.X.shape == (c.horizon + 1, 8) and sol.U.shape == (c.horizon, 2)
        np.testing.assert_array_equal(sol.X[0], X0)
        # Toward +x: pitch up, no roll.
        assert sol.U[0, 1] > 0.05 and abs(sol.U[0, 0]) < 1e-3
        assert np.all(np.abs(sol.U) <= c.u_max + 1e-6)
        du = np.diff(np.vstack([np.zeros(2), sol.U]), axis=0)
        assert np.all(np.abs(du) <= c.du_max + 1e-6)
        # The plan obeys the model's own RK4 step, with the friction smoothing raised to what
        # the step resolves, to Ipopt's acceptable-level constraint tolerance (1e-2; measured
        # <= 1.3e-4).
        p = model.parameters_for_step(model.nominal_parameters(), c.time_step, "rk4")
        assert p[model.parameter_index("tanh_eps")] > model.nominal_parameters()[4]
        for k in range(c.horizon):
            np.testing.assert_allclose(
                model.discrete_step(sol.X[k], sol.U[k], p, c.time_step), sol.X[k + 1], atol=1e-3)
        # It gets to the goal within the 0.8 s horizon.
        assert np.linalg.norm(sol.X[-1, :2] - GOAL) < 0.01

    def test_position_limit_keeps_the_plan_off_the_edge_but_not_off_the_goal(self):
        # Fast toward +x, 5 cm before a 0.1 m goal: the unbounded plan overshoots to 0.134 m.
        X0 = np.array([0.05, -0.02, 0.35, -0.1, 0.0, 0.1, 0.0, 0.5])
        free = TrayTiltMpc(make_model(), config_for_tests())
        bounded = TrayTiltMpc(make_model(), config_for_tests(position_limit=[0.11, 0.1]))
        assert bounded.num_decision_variables() == free.num_decision_variables() + 2 * 16
        overshoot = {}
        for name, mpc in (("free", free), ("bounded", bounded)):
            sol = mpc.solve(X0, GOAL)
            assert sol.success, sol.solver_status
            overshoot[name] = sol.X[:, 0].max()
            assert np.linalg.norm(sol.X[-1, :2] - GOAL) < 0.01
        assert overshoot["free"] > 0.13
        # 0.11 m is out of reach from this state: the plan brakes as hard as it can instead.
        assert overshoot["bounded"] < 0.117
        # A goal beyond the limit widens it to the goal, which is then reached without
        # overshoot (the free plan passes 0.1356 m).
        sol = bounded.solve(X0, np.array([0.13, 0.0]))
        assert sol.success and abs(sol.X[-1, 0] - 0.13) < 1e-3
        assert sol.X[:, 0].max() < 0.1305
        assert TrayTiltMpcConfig.paper().position_bounded() is False

    def test_semi_implicit_plan_obeys_the_model(self):
        model = make_model("sphere")
        mpc = TrayTiltMpc(model, config_for_tests(integrator="semi_implicit_euler", time_step=0.02,
                                             horizon=20))
        sol = mpc.solve(np.zeros(8), GOAL)
        assert sol.success, sol.solver_status
        for k in range(mpc.horizon):
            np.testing.assert_allclose(
                model.discrete_step(sol.X[k], sol.U[k], model.nominal_parameters(), 0.02,
                                    "semi_implicit_euler"), sol.X[k + 1], atol=1e-4)

    def test_parameters_change_the_plan(self, cube_mpc):
        model = cube_mpc.model
        slippery = model.nominal_parameters()
        rough = slippery.copy()
        rough[model.parameter_index("mu")] = 0.3
        a, b = cube_mpc.solve(np.zeros(8), GOAL, slippery), cube_mpc.solve(np.zeros(8), GOAL, rough)
        assert a.success and b.success
        # More friction needs more tilt.
        assert b.U[:4, 1].sum() > a.U[:4, 1].sum() + 0.05

    def test_solution_reports_the_time_inside_the_transition_constraint(self, cube_mpc):
        """Every call Ipopt makes is counted: a solve evaluates the transitions at least
        at its start point, the time is part of the solve's, and the counters restart
        with each solve."""
        transitions = cube_mpc._transitions
        calls = []
        original = transitions._evaluate

        def spy(v):
            calls.append(1)
            return original(v)

        transitions._evaluate = spy
        try:
            sol = cube_mpc.solve([0.05, 0, 0, 0, 0, 0, 0, 0], [0.1, 0.0])
        finally:
            del transitions._evaluate
        assert sol.success
        assert sol.transition_evaluations >= 2 and sol.transition_evaluations >= len(calls) / 2
        assert sol.transition_evaluations <= len(calls)
        assert 0.0 < sol.transitions_ms < sol.solve_time_ms
        warm = cube_mpc.solve([0.05, 0, 0, 0, 0, 0, 0, 0], [0.1, 0.0],
                              initial_guess=sol.decision_variables)
        assert 1 <= warm.transition_evaluations < sol.transition_evaluations
        assert 0.0 < warm.transitions_ms < warm.solve_time_ms

    def test_non_finite_input_does_not_call_the_solver(self, cube_mpc):
        X0 = np.zeros(8)
        X0[2] = math.nan
        sol = cube_mpc.solve(X0, GOAL)
        assert not sol.success and sol.solve_time_ms == 0.0
        assert "non-finite" in sol.solver_status

    def test_shifted_guess(self, cube_mpc):
        z = np.arange(cube_mpc.num_decision_variables(), dtype=float)
        shifted = cube_mpc.shifted_guess(z, 1)
        N = cube_mpc.horizon
        X_of = lambda v: v[cube_mpc._X_indices].reshape(N + 1, 8)  # noqa: E731
        U_of = lambda v: v[cube_mpc._U_indices].reshape(N, 2)  # noqa: E731
        np.testing.assert_array_equal(U_of(shifted)[:-1], U_of(z)[1:])
        np.testing.assert_array_equal(U_of(shifted)[-1], U_of(z)[-1])
        np.testing.assert_array_equal(X_of(shifted)[1:-1], X_of(z)[2:])
        np.testing.assert_array_equal(X_of(shifted)[0], X_of(z)[0])  # X0 is not a knot var


def random_knots(model, N, seed=0):
    """A decision vector [X, U, P] of the batched transitions at a random, moving state."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(N + 1, 8)) * [0.05, 0.05, 0.1, 0.1, 0.2, 0.2, 1.0, 1.0]
    U = rng.uniform(-0.3, 0.3, size=(N, 2))
    P = model.parameters_for_step(model.nominal_parameters(), 0.05)
    return X, U, P, np.concatenate([X.ravel(), U.ravel(), P])


class TestBatchedTransitions:
    """The numpy-evaluated transition constraint against the model's own step and AutoDiff."""

    @pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
    @pytest.mark.parametrize("method, dt", [("rk4", 0.05), ("semi_implicit_euler", 0.02)])
    def test_residuals_and_jacobian_are_the_models(self, shape, method, dt):
        model = make_model(shape)
        N = 4
        dut = _BatchedTransitions(model, N, dt, method)
        X, U, P, v = random_knots(model, N)
        expected = np.concatenate([X[k + 1] - model.discrete_step(X[k], U[k], P, dt, method)
                                   for k in range(N)])
        np.testing.assert_allclose(dut(v), expected, rtol=0, atol=1e-14)

        # The reference Jacobian: AutoDiff through the model's discrete_step.
        va = InitializeAutoDiff(v).reshape(-1)
        Xa, Ua, Pa = va[:8 * (N + 1)].reshape(N + 1, 8), va[8 * (N + 1):-6].reshape(N, 2), va[-6:]
        reference = ExtractGradient(np.concatenate(
            [Xa[k + 1] - model.discrete_step(Xa[k], Ua[k], Pa, dt, method) for k in range(N)]))
        result = dut(va)
        np.testing.assert_allclose(ExtractValue(result).reshape(-1), expected, atol=1e-14)
        # Central differences: ~1e-9 here.
        np.testing.assert_allclose(ExtractGradient(result), reference, rtol=0, atol=1e-7)
        # The declared sparsity holds every nonzero and much less than the dense block.
        declared = np.zeros(reference.shape, dtype=bool)
        rows, cols = zip(*dut.sparsity_pattern())
        declared[list(rows), list(cols)] = True
        assert not np.any(reference[~declared])
        assert declared.sum() < 0.25 * declared.size

    def test_input_gradient_is_chained(self):
        model = make_model("cube")
        dut = _BatchedTransitions(model, 3, 0.05, "rk4")
        *_, v = random_knots(model, 3)
        G = np.random.default_rng(1).normal(size=(v.size, 2))
        result = dut(InitializeAutoDiff(v, G).reshape(-1))
        np.testing.assert_allclose(ExtractGradient(result), dut.jacobian(v) @ G, atol=1e-12)

    def test_symbolic_evaluation(self):
        model = make_model("sphere")
        dut = _BatchedTransitions(model, 2, 0.05, "rk4")
        *_, v = random_knots(model, 2)
        variables = [Variable(f"v{i}") for i in range(v.size)]
        residuals = dut(np.array(variables))
        assert all(isinstance(r, Expression) for r in residuals)
        env = dict(zip(variables, v))
        np.testing.assert_allclose([r.Evaluate(env) for r in residuals], dut(v), atol=1e-12)

    def test_program_uses_one_sparse_transition_constraint(self, cube_mpc):
        prog = cube_mpc.prog()
        generic = prog.generic_constraints()
        assert len(generic) == 1
        assert generic[0].evaluator().get_description() == TRANSITION_DESCRIPTION
        N = cube_mpc.horizon
        # X, U, P, goal, u_prev, velocity slacks.
        assert prog.num_vars() == (N + 1) * 8 + N * 2 + 6 + 2 + 2 + N * 2

    def test_symbolic_transcription_plans_alike(self, cube_mpc):
        """Both transcriptions solve the same problem, to Ipopt's loose tolerances: the first
        command agrees (measured within 0.006 rad) and the batched plan is at least as good
        (measured 0-3% cheaper: the lifted problem stops earlier); later commands can differ
        by ~0.06 rad along directions the cost hardly sees."""
        symbolic = TrayTiltMpc(cube_mpc.model, config_for_tests(transcription="symbolic"))
        for X0 in (np.zeros(8), np.array([0.02, -0.01, 0.03, 0.0, 0.0, 0.02, 0.0, 0.0])):
            a, b = cube_mpc.solve(X0, GOAL), symbolic.solve(X0, GOAL)
            assert a.success and b.success
            assert a.cost <= 1.02 * b.cost, (a.cost, b.cost)
            np.testing.assert_allclose(a.U[0], b.U[0], atol=0.01)
            np.testing.assert_allclose(a.X[-1, :2], b.X[-1, :2], atol=1e-3)
        assert symbolic.num_decision_variables() > 4 * cube_mpc.num_decision_variables()


def test_casadi_translation_solves_the_same_problem(cube_mpc):
    pytest.importorskip("casadi")
    from dart_drake.evaluation import casadi_mpc
    mpc, model = cube_mpc, cube_mpc.model
    params = model.parameters_for_step(model.nominal_parameters(), mpc.config.time_step)
    X0 = np.array([0.01, 0.0, 0.05, 0.0, 0.0, 0.05, 0.0, 0.0])
    guess = mpc.rollout_guess(X0, params, np.zeros((mpc.horizon, 2)))
    drake = mpc.solve(X0, GOAL, initial_guess=guess)
    assert drake.success
    program = casadi_mpc.CasadiProgram(mpc.prog(), casadi_mpc.casadi_ipopt_options(mpc),
                                       casadi_mpc.transition_translator(mpc))
    x, success, _ = program.solve(guess)
    assert success
    cost = casadi_mpc._cost(mpc.prog(), x)
    assert abs(cost - drake.cost) <= 0.02 * drake.cost
    U = x[mpc._U_indices].reshape(-1, 2)
    np.testing.assert_allclose(U[:4], drake.U[:4], atol=0.01)


def test_bench_mpc_reports_the_keys():
    pytest.importorskip("casadi")
    from dart_drake.evaluation.benchmarks import bench_mpc
    from dart_drake.scenario import LoadScenario
    scenario = LoadScenario("default")
    scenario.station = "gimbal"
    result = bench_mpc(scenario, seconds=0.3)
    for key in ("drake_ms_median", "drake_ms_p99", "casadi_ms_median", "ratio",
                "loop_realtime_factor", "drake_transitions_ms_median", "drake_solver_ms_median",
                "drake_transitions_share"):
        assert isinstance(result[key], float) and result[key] > 0.0, (key, result)
    assert result["drake_transitions_share"] < 1.0


def test_bench_mpc_rmpc_reports_the_rls_step_and_pmpc_beside_it():
    pytest.importorskip("casadi")
    from dart_drake.evaluation.benchmarks import bench_mpc
    from dart_drake.scenario import LoadScenario
    scenario = LoadScenario("default")
    scenario.station = "gimbal"
    result = bench_mpc(scenario, seconds=0.3, method="rmpc")
    assert result["method"] == "rmpc" and result["rls_updates_timed"] == 151
    for key in ("rls_update_us_median", "rls_update_us_p99", "pmpc_loop_realtime_factor",
                "loop_realtime_factor", "loop_realtime_factor_vs_pmpc"):
        assert isinstance(result[key], float) and result[key] > 0.0, (key, result)
    assert result["rls_update_us_p99"] >= result["rls_update_us_median"]


def closed_loop(mpc, plant_model, goal, T, substeps=10):
    """Runs solve() in a loop against the model integrated with RK4 substeps."""
    c = mpc.config
    X, u, warm = np.zeros(8), np.zeros(2), None
    errors, fails = [], 0
    for _ in range(int(round(T / c.time_step))):
        guess = mpc.shifted_guess(warm, 1) if warm is not None else None
        sol = mpc.solve(X, goal, None, u, initial_guess=guess)
        if sol.success or sol.stopped_by_limit:
            warm = sol.decision_variables
        if sol.success:
            u = sol.U[0]
        else:
            fails += 1
        for _ in range(substeps):
            X = plant_model.discrete_step(X, u, plant_model.nominal_parameters(),
                                          c.time_step / substeps)
        errors.append(np.linalg.norm(X[:2] - goal))
    return np.array(errors), fails


class TestClosedLoop:
    @pytest.mark.parametrize("shape, goal", [
        ("cube", (0.1, 0.0)), ("cylinder", (0.0, -0.1)), ("sphere", (-0.0707, 0.0707))])
    def test_reaches_the_goal_within_a_millimetre(self, shape, goal):
        """1 kg, mu 0.1, from the centre to a goal 0.1 m away: |e| < 1 mm from t = 2 s to 3 s
        (measured 0.75-1.05 s with these defaults)."""
        model = make_model(shape)
        mpc = TrayTiltMpc(model, config_for_tests())
        errors, fails = closed_loop(mpc, model, np.array(goal), T=3.0)
        steps_per_s = int(round(1.0 / mpc.config.time_step))
        assert np.all(errors[2 * steps_per_s - 1:] < 1e-3), errors[::steps_per_s // 4]
        assert fails <= 3

    def test_rough_cube(self):
        """mu 0.2 needs the step-regularised friction (measured: 1.9-2.1 s to 1 mm, 0.3 mm
        left over because the MPC's model creeps where the plant's sticks)."""
        model = PhysicsObjectTrayModel(PhysicsModelConfig(shape="cube", mass=1.0, friction=0.2))
        mpc = TrayTiltMpc(model, config_for_tests())
        errors, fails = closed_loop(mpc, model, GOAL, T=3.5)
        steps_per_s = int(round(1.0 / mpc.config.time_step))
        assert np.all(errors[int(2.5 * steps_per_s) - 1:] < 1e-3), errors[::steps_per_s // 4]
        assert fails <= 3


class TestLeafSystem:
    def test_ports(self, cube_mpc):
        N = cube_mpc.horizon
        inputs = {cube_mpc.get_input_port(i).get_name(): cube_mpc.get_input_port(i).size()
                  for i in range(cube_mpc.num_input_ports())}
        outputs = {cube_mpc.get_output_port(i).get_name(): cube_mpc.get_output_port(i).size()
                   for i in range(cube_mpc.num_output_ports())}
        assert inputs == {"object_state": 8, "goal": 2, "parameters": 6}
        assert outputs == {"tilt_command": 2, "planned_trajectory": (N + 1) * 8, "status": 5}
        assert len(STATUS_FIELDS) == 5

    def test_outputs_hold_the_last_solve(self, cube_mpc):
        mpc = cube_mpc
        period = mpc.config.resolved_period()
        context = mpc.CreateDefaultContext()
        X0 = np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        mpc.GetInputPort("object_state").FixValue(context, X0)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        out = lambda name: mpc.GetOutputPort(name).Eval(context)  # noqa: E731
        np.testing.assert_array_equal(out("tilt_command"), [0.0, 0.0])
        np.testing.assert_array_equal(out("status"), np.zeros(5))

        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(0.5 * period)  # the update at t = 0
        first = mpc.solve(X0, GOAL, None, np.zeros(2))
        assert first.success
        np.testing.assert_allclose(out("tilt_command"), first.U[0], atol=1e-12)
        np.testing.assert_allclose(out("planned_trajectory"), first.X.reshape(-1), atol=1e-12)
        status = out("status")
        assert status[0] == STATUS_OK and status[1] > 0.0
        np.testing.assert_array_equal(status[2:], [0, 0, 1])

        # Held: a new input changes nothing until the next update.
        X1 = X0 + np.array([0.002, 0, 0.01, 0, 0, 0.01, 0, 0])
        mpc.GetInputPort("object_state").FixValue(context, X1)
        np.testing.assert_allclose(out("tilt_command"), first.U[0], atol=1e-12)

        simulator.AdvanceTo(1.5 * period)  # the update at t = period, warm-started
        second = mpc.solve(X1, GOAL, None, first.U[0],
                           initial_guess=mpc.shifted_guess(first.decision_variables, 1))
        np.testing.assert_allclose(out("tilt_command"), second.U[0], atol=1e-12)
        np.testing.assert_array_equal(out("status")[[0, 2, 3, 4]], [STATUS_OK, 0, 0, 2])

    def test_failures_fall_back_then_level_the_tray(self):
        config = config_for_tests(max_consecutive_failures=3)
        mpc = TrayTiltMpc(make_model("cube"), config)
        period = config.resolved_period()
        context = mpc.CreateDefaultContext()
        state_port = mpc.GetInputPort("object_state")
        state_port.FixValue(context, np.zeros(8))
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        out = lambda name: mpc.GetOutputPort(name).Eval(context)  # noqa: E731
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(0.5 * period)
        good = mpc.solve(np.zeros(8), GOAL, None, np.zeros(2))
        np.testing.assert_allclose(out("tilt_command"), good.U[0], atol=1e-12)

        bad = np.zeros(8)
        bad[0] = math.nan
        state_port.FixValue(context, bad)
        expected = [
            # status, solve_ms, consecutive, total, solves; command
            ([STATUS_FALLBACK, 0.0, 1, 1, 2], good.U[1]),
            ([STATUS_FALLBACK, 0.0, 2, 2, 3], good.U[2]),
            ([STATUS_SAFE, 0.0, 3, 3, 4], np.zeros(2)),
            ([STATUS_SAFE, 0.0, 4, 4, 5], np.zeros(2)),
        ]
        for i, (status, u) in enumerate(expected):
            simulator.AdvanceTo((i + 1.5) * period)
            np.testing.assert_array_equal(out("status"), status)
            np.testing.assert_allclose(out("tilt_command"), u, atol=1e-12)
        # The last fallback (two periods after the good solve) published the plan shifted by
        # two knots, its end repeated; the safe updates leave it as it was.
        N = mpc.horizon
        np.testing.assert_allclose(out("planned_trajectory").reshape(N + 1, 8),
                                   good.X[np.minimum(np.arange(N + 1) + 2, N)], atol=1e-12)

        # A finite state again: the next solve succeeds and the counter resets.
        state_port.FixValue(context, np.zeros(8))
        simulator.AdvanceTo(5.5 * period)
        np.testing.assert_array_equal(out("status")[[0, 2, 3, 4]], [STATUS_OK, 0, 4, 6])

    def test_closed_loop_diagram(self):
        model = make_model("cube")
        builder = DiagramBuilder()
        mpc = builder.AddNamedSystem("mpc", TrayTiltMpc(model, config_for_tests()))
        plant = builder.AddNamedSystem("plant", ObjectTrayPlant(model))
        goal = builder.AddNamedSystem("goal", ConstantVectorSource(GOAL))
        params = builder.AddNamedSystem("params", ConstantVectorSource(model.nominal_parameters()))
        builder.Connect(plant.get_output_port(), mpc.GetInputPort("object_state"))
        builder.Connect(goal.get_output_port(), mpc.GetInputPort("goal"))
        builder.Connect(params.get_output_port(), mpc.GetInputPort("parameters"))
        builder.Connect(mpc.GetOutputPort("tilt_command"), plant.get_input_port())
        builder.ExportOutput(mpc.GetOutputPort("status"), "status")
        diagram = builder.Build()
        graph = diagram.GetGraphvizString()
        for port in ("object_state", "goal", "parameters", "tilt_command", "planned_trajectory"):
            assert port in graph

        simulator = Simulator(diagram)
        simulator.AdvanceTo(2.0)
        context = diagram.GetMutableSubsystemContext(plant, simulator.get_mutable_context())
        X = plant.get_output_port().Eval(context)
        assert np.linalg.norm(X[:2] - GOAL) < 1e-3
        status = diagram.GetOutputPort("status").Eval(simulator.get_context())
        period = mpc.config.resolved_period()
        # Updates at t = 0, period, ..., strictly before 2.0 s.
        assert status[4] == pytest.approx(round(2.0 / period))
        assert status[0] == STATUS_OK and status[3] <= 3
