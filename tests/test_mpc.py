"""Tests of dart_drake.systems.mpc: the program, closed-loop convergence and the LeafSystem."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from dart_drake.dynamics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.systems.mpc import (
    STATUS_FALLBACK,
    STATUS_FIELDS,
    STATUS_OK,
    STATUS_SAFE,
    STATUS_TEXT_CONVERGED_AT_START,
    TrayTiltMpc,
    TrayTiltMpcConfig,
    status_index,
)

GOAL = np.array([0.1, 0.0])


def make_model(shape="cube", **kwargs):
    kwargs.setdefault("friction", 0.1)
    return PhysicsObjectTrayModel(PhysicsModelConfig(shape=shape, mass=1.0, **kwargs))


def config_for_tests(**kwargs) -> TrayTiltMpcConfig:
    """The default config with generous Ipopt time caps: a solve that hits a CPU-time cap
    on a loaded machine would make results depend on the load (iteration counts do not).
    These tests' models have the linear servo (`make_model`), which reaches a pulse's tilt
    within 3 knots: the pulse is 3 knots and not retried at rest, as tuned for it. The
    defaults (5 knots, retried below 1 mm/s) go with the closed loop's servo limits:
    `TestServoLimitedBreakaway`."""
    kwargs.setdefault("ipopt_max_cpu_time", 3.0)
    kwargs.setdefault("ipopt_max_cpu_time_cold", 6.0)
    kwargs.setdefault("breakaway_steps", 3)
    kwargs.setdefault("breakaway_rest_speed", 0.0)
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
        ("ipopt_tol", 0.0), ("position_limit", [0.1]), ("position_limit", [0.1, -0.1]),
        ("edge_margin", -0.01), ("position_limit_weight", math.inf), ("v_max_weight", -1.0),
        ("cold_start_rounds", 0), ("ipopt_acceptable_iter", -1), ("breakaway_tilt", 0.7),
        ("breakaway_steps", 17), ("breakaway_max_speed", math.nan),
        ("ipopt_limited_memory_max_history", 0), ("breakaway_updates", 0),
        ("constraint_screening", 1.5), ("constraint_screening", -0.1),
        ("breakaway_min_progress", 1.5), ("breakaway_hold_horizons", -1.0),
        ("breakaway_hold_radius", math.inf), ("breakaway_retry_change", -0.05),
        ("breakaway_retry_change", math.nan), ("rollout_backend", "fortran"),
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


class TestObjective:
    """The cost the MPC minimises, at known points and against finite differences."""

    def test_value_at_rest_is_the_position_error_of_every_knot(self, cube_mpc):
        c = cube_mpc.config
        cube_mpc.solve(np.zeros(8), GOAL)  # sets the data (state, goal, parameters)
        # Level tray, object at rest, no commands: only the position error counts, at
        # knots 1..N (the last one Q_N_scale times).
        J = cube_mpc.objective(np.zeros((c.horizon, 2)))
        expected = c.Qp * (GOAL @ GOAL) * (c.horizon - 1 + c.Q_N_scale)
        assert J == pytest.approx(expected, rel=1e-12)

    def test_penalties_add_the_squared_excess(self):
        c = config_for_tests(Qp=0.0, Qv=0.0, QR_u=0.0, QR_du=0.0, position_limit=[0.02, 0.3])
        mpc = TrayTiltMpc(make_model("sphere"), c)
        X0 = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
        mpc.solve(X0, np.array([0.0, 0.0]))
        U = np.zeros((c.horizon, 2))
        X = mpc._rollout.rollout(X0, U, mpc.effective_parameters())
        v_excess = np.maximum(np.abs(X[1:, 2:4]) - c.v_max, 0.0)
        p_excess = np.maximum(np.abs(X[1:, 0:2]) - [0.02, 0.3], 0.0)
        assert v_excess.max() > 0.05 and p_excess.max() > 0.05  # both bounds active
        expected = (c.v_max_weight * np.sum(v_excess ** 2)
                    + c.position_limit_weight * np.sum(p_excess ** 2))
        assert mpc.objective(U) == pytest.approx(expected, rel=1e-12)

    @pytest.mark.parametrize("shape", ["cube", "cylinder"])
    def test_gradient_is_the_derivative(self, shape):
        mpc = TrayTiltMpc(make_model(shape, friction=0.2), config_for_tests(
            position_limit=[0.05, 0.05], Q_tilt=1.0, Q_tilt_rate=0.1))
        X0 = np.array([0.03, -0.02, 0.15, 0.1, 0.05, 0.0, 0.0, 0.2])
        mpc.solve(X0, np.array([0.1, 0.05]), u_prev=np.array([0.05, -0.05]))
        U = np.random.default_rng(3).uniform(-0.3, 0.4, 2 * mpc.horizon)
        J, grad = mpc.objective(U, gradient=True)
        h = 1e-6
        fd = np.array([(mpc.objective(U + h * e) - mpc.objective(U - h * e)) / (2 * h)
                       for e in np.eye(U.size)])
        np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(grad).max())

    def test_known_optimum_without_tracking(self):
        """With Qp = Qv = 0 the problem is min sum QR_u |u_k|^2 + QR_du |u_k - u_(k-1)|^2 from
        u_prev: linear, its optimum solves a tridiagonal system. The MPC reaches it."""
        c = config_for_tests(Qp=0.0, Qv=0.0, v_max_weight=0.0, ipopt_tol=1e-8,
                             ipopt_acceptable_iter=0)
        mpc = TrayTiltMpc(make_model("sphere"), c)
        u_prev = np.array([0.1, -0.05])
        n = c.horizon
        D = np.eye(n) - np.eye(n, k=-1)
        H = c.QR_u * np.eye(n) + c.QR_du * D.T @ D
        b = np.zeros(n)
        b[0] = c.QR_du
        expected = np.outer(np.linalg.solve(H, b), u_prev)  # (n, 2)
        J_star = (c.QR_u * np.sum(expected ** 2)
                  + c.QR_du * np.sum(np.diff(np.vstack([u_prev, expected]), axis=0) ** 2))
        sol = mpc.solve(np.zeros(8), np.zeros(2), u_prev=u_prev,
                        initial_guess=np.zeros(2 * n))
        assert sol.success, sol.solver_status
        np.testing.assert_allclose(sol.U, expected, atol=1e-6)
        assert sol.cost == pytest.approx(J_star, rel=1e-6)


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
        assert np.all(np.abs(sol.U) <= c.u_max + 1e-9)
        du = np.diff(np.vstack([np.zeros(2), sol.U]), axis=0)
        assert np.all(np.abs(du) <= c.du_max + 1e-9)
        # The plan is the model's own RK4 rollout, with the friction smoothing raised to what
        # the step resolves.
        p = mpc.effective_parameters()
        assert p[model.parameter_index("tanh_eps")] > model.nominal_parameters()[4]
        X = X0
        for k in range(c.horizon):
            X = model.discrete_step(X, sol.U[k], p, c.time_step)
            np.testing.assert_allclose(sol.X[k + 1], X, atol=1e-14)
        # It gets to the goal within the 0.8 s horizon, near the velocity bound.
        assert np.linalg.norm(sol.X[-1, :2] - GOAL) < 0.01
        assert 0.15 < np.abs(sol.X[:, 2]).max() < 1.05 * c.v_max
        assert sol.rounds >= 1 and sol.evaluations > sol.rounds

    def test_position_limit_keeps_the_plan_off_the_edge_but_not_off_the_goal(self):
        # Fast toward +x, 5 cm before a 0.1 m goal: the unbounded plan overshoots.
        X0 = np.array([0.05, -0.02, 0.35, -0.1, 0.0, 0.1, 0.0, 0.5])
        free = TrayTiltMpc(make_model(), config_for_tests())
        bounded = TrayTiltMpc(make_model(), config_for_tests(position_limit=[0.11, 0.1]))
        assert bounded.num_decision_variables() == free.num_decision_variables()
        overshoot = {}
        for name, mpc in (("free", free), ("bounded", bounded)):
            sol = mpc.solve(X0, GOAL)
            assert sol.success, sol.solver_status
            overshoot[name] = sol.X[:, 0].max()
            assert np.linalg.norm(sol.X[-1, :2] - GOAL) < 0.01
        assert overshoot["free"] > 0.125
        assert overshoot["bounded"] < overshoot["free"] - 0.005
        # A goal beyond the limit widens it to the goal.
        sol = bounded.solve(X0, np.array([0.13, 0.0]))
        assert sol.success and abs(sol.X[-1, 0] - 0.13) < 2e-3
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
                                    "semi_implicit_euler"), sol.X[k + 1], atol=1e-14)

    def test_parameters_change_the_plan(self, cube_mpc):
        model = cube_mpc.model
        slippery = model.nominal_parameters()
        rough = slippery.copy()
        rough[model.parameter_index("mu")] = 0.3
        a, b = cube_mpc.solve(np.zeros(8), GOAL, slippery), cube_mpc.solve(np.zeros(8), GOAL, rough)
        assert a.success and b.success
        # More friction needs more tilt.
        assert b.U[:4, 1].sum() > a.U[:4, 1].sum() + 0.05

    def test_warm_solve_is_cheaper_and_preconditioning_keeps_the_optimum(self, cube_mpc):
        X0 = np.array([0.04, 0.0, 0.15, 0.0, 0.0, 0.1, 0.0, 0.3])
        cold = cube_mpc.solve(X0, GOAL)
        warm = cube_mpc.solve(X0, GOAL, initial_guess=cold.decision_variables)
        assert cold.success and warm.success
        assert warm.evaluations < cold.evaluations and warm.rounds == 1
        plain = TrayTiltMpc(cube_mpc.model, config_for_tests(preconditioning=False))
        other = plain.solve(X0, GOAL, initial_guess=cold.decision_variables)
        assert other.success
        # Both stop at Ipopt's acceptable level (objective change < 1e-5 relative).
        assert abs(other.cost - warm.cost) <= 1e-3 * warm.cost
        assert 0.0 < warm.model_ms < warm.solve_time_ms

    def test_non_finite_input_does_not_call_the_solver(self, cube_mpc):
        X0 = np.zeros(8)
        X0[2] = math.nan
        sol = cube_mpc.solve(X0, GOAL)
        assert not sol.success and sol.solve_time_ms == 0.0
        assert "non-finite" in sol.solver_status

    def test_shifted_guess(self, cube_mpc):
        U = np.arange(cube_mpc.num_decision_variables(), dtype=float)
        shifted = cube_mpc.shifted_guess(U, 1).reshape(-1, 2)
        U = U.reshape(-1, 2)
        np.testing.assert_array_equal(shifted[:-1], U[1:])
        np.testing.assert_array_equal(shifted[-1], U[-1])
        np.testing.assert_array_equal(cube_mpc.shifted_guess(U.reshape(-1), 3).reshape(-1, 2)[-4:],
                                      np.tile(U[-1], (4, 1)))

    def test_feasible_commands(self, cube_mpc):
        c = cube_mpc.config
        U = np.tile([0.6, -0.6], (c.horizon, 1))
        U[5] = [-0.6, 0.6]
        F = cube_mpc.feasible_commands(U, np.array([0.0, 0.0])).reshape(-1, 2)
        du = np.diff(np.vstack([[0.0, 0.0], F]), axis=0)
        assert np.all(np.abs(du) <= c.du_max + 1e-15) and np.all(np.abs(F) <= c.u_max)
        np.testing.assert_allclose(F[:5, 0], [0.12, 0.24, 0.36, 0.48, 0.6])
        np.testing.assert_allclose(F[5], [0.48, -0.48])

    def test_screened_rows_keep_the_optimum(self, cube_mpc):
        """From rest the first commands ride du_max: the program with only the rows near
        their bound reaches the full program's optimum, inside every bound."""
        full = TrayTiltMpc(cube_mpc.model, config_for_tests(constraint_screening=0.0))
        for X0 in (np.zeros(8), np.array([0.04, 0.0, 0.15, 0.0, 0.0, 0.1, 0.0, 0.3])):
            a, b = cube_mpc.solve(X0, GOAL), full.solve(X0, GOAL)
            assert a.success and b.success
            assert a.cost == pytest.approx(b.cost, rel=1e-3)
            c = cube_mpc.config
            du = np.diff(np.vstack([np.zeros(2), a.U]), axis=0)
            assert np.all(np.abs(a.U) <= c.u_max) and np.all(np.abs(du) <= c.du_max + 1e-12)
        assert np.abs(du).max() == pytest.approx(c.du_max)  # the bound is active

    def test_screen_selects_the_rows_near_their_bound(self, cube_mpc):
        """Rows (du then U, knot-major, roll then pitch) whose magnitude reaches half their
        bound (du_max 0.12, u_max 0.6)."""
        N = cube_mpc.horizon
        cube_mpc.solve(np.zeros(8), GOAL, u_prev=np.array([0.0, 0.1]))  # sets u_prev
        U = np.zeros((N, 2))
        U[0] = [0.0, 0.1]    # du_0 = 0
        U[1] = [0.0, 0.2]    # du_1 pitch 0.1 >= 0.06: row 3
        U[2:] = [0.25, 0.2]  # du_2 roll 0.25: row 4; |u| < 0.3 everywhere
        expected = np.zeros(4 * N, bool)
        expected[[3, 4]] = True
        np.testing.assert_array_equal(cube_mpc._screen(U.reshape(-1)), expected)
        U[3:] = [0.25, 0.3]  # du_3 pitch 0.1: row 7; pitch 0.3 from knot 3 on: U rows
        expected[7] = True
        expected[2 * N + 2 * np.arange(3, N) + 1] = True
        np.testing.assert_array_equal(cube_mpc._screen(U.reshape(-1)), expected)
        # Two points: the union (level commands: du_0 = -u_prev, row 1).
        expected[1] = True
        np.testing.assert_array_equal(
            cube_mpc._screen(np.zeros(2 * N), U.reshape(-1)), expected)
        full = TrayTiltMpc(cube_mpc.model, config_for_tests(constraint_screening=0.0))
        full.solve(np.zeros(8), GOAL)
        assert full._screen(np.zeros(2 * N)).all()

    def test_a_converged_start_is_returned_without_calling_ipopt(self, cube_mpc):
        """The object at rest on the goal, the tray level: no input row near its bound and
        a zero gradient, so the solve returns its start after the one evaluation of the
        preconditioning; with every row kept (screening 0) Ipopt runs and returns the same
        start, which the shortcut must reproduce exactly."""
        X0 = np.array([GOAL[0], GOAL[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        level = np.zeros(2 * cube_mpc.horizon)
        sol = cube_mpc.solve(X0, GOAL, initial_guess=level)
        assert sol.success and not sol.stopped_by_limit
        assert sol.solver_status == STATUS_TEXT_CONVERGED_AT_START
        assert sol.evaluations == 1
        np.testing.assert_array_equal(sol.decision_variables, level)
        full = TrayTiltMpc(cube_mpc.model, config_for_tests(constraint_screening=0.0))
        ipopt = full.solve(X0, GOAL, initial_guess=level)
        assert ipopt.success and ipopt.solver_status != STATUS_TEXT_CONVERGED_AT_START
        np.testing.assert_allclose(ipopt.decision_variables, level, atol=1e-6)
        assert sol.cost == pytest.approx(ipopt.cost, abs=1e-12)
        # Sliding towards the goal the gradient is not within tol: Ipopt runs.
        moved = cube_mpc.solve(X0 + [-0.02, 0, 0.1, 0, 0, 0, 0, 0], GOAL, initial_guess=level)
        assert moved.solver_status != STATUS_TEXT_CONVERGED_AT_START and moved.cost > 0

    def test_a_starved_solve_is_never_worse_than_its_start(self, cube_mpc):
        X0 = np.array([0.04, 0.0, 0.15, 0.0, 0.0, 0.1, 0.0, 0.3])
        starved = TrayTiltMpc(cube_mpc.model, config_for_tests(ipopt_max_iter=1))
        guess = starved.feasible_commands(np.zeros(2 * starved.horizon), np.zeros(2))
        sol = starved.solve(X0, GOAL, initial_guess=guess)
        assert sol.success and sol.stopped_by_limit
        assert sol.cost <= starved.objective(guess)
        converged = TrayTiltMpc(cube_mpc.model, config_for_tests(ipopt_max_iter=100)).solve(
            X0, GOAL, initial_guess=guess)
        assert converged.success and not converged.stopped_by_limit
        assert converged.cost < sol.cost

    def test_breakaway_moves_an_object_held_by_stiction(self):
        """mu 0.2 cube at rest 6 mm short of the goal, the tray level: every plan near
        'hold level' leaves it there (a drive below the friction limit holds it), so the
        warm-started solve keeps it there; the break-away guess finds a plan that moves it."""
        model = make_model("cube", friction=0.2)
        mpc = TrayTiltMpc(model, config_for_tests())
        X0 = np.array([0.094, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        stay = mpc.solve(X0, GOAL, initial_guess=np.zeros(2 * mpc.horizon))
        assert stay.success and stay.breakaway == ""
        assert np.abs(stay.X[-1, 0] - X0[0]) < 1e-4
        moved = mpc.solve(X0, GOAL, initial_guess=np.zeros(2 * mpc.horizon), breakaway=True)
        assert moved.success and moved.breakaway == "won"
        assert moved.cost < 0.5 * stay.cost
        assert abs(moved.X[-1, 0] - GOAL[0]) < 2e-3
        assert mpc.breakaway_guess(X0, GOAL).reshape(-1, 2)[0] == pytest.approx([0.0, 0.3])

    def test_breakaway_is_judged_over_a_longer_future(self):
        """mu 0.25 cube at rest 2 mm short: over one horizon, holding (2 mm for N knots)
        costs less than the smallest pulse that breaks it away, so with the terminal error
        counted over no more horizons the pulse loses and the object stays 2 mm off; counted
        over ``breakaway_hold_horizons`` (default 2) more, the pulse wins and ends the move
        (measured: 0.10 mm in the model). ``cost`` is the configured objective's either way."""
        model = make_model("cube", friction=0.25)
        X0 = np.array([GOAL[0] - 0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        myopic = TrayTiltMpc(model, config_for_tests(breakaway_hold_horizons=0.0))
        mpc = TrayTiltMpc(model, config_for_tests())
        assert mpc.config.breakaway_hold_horizons == 2.0
        level = np.zeros(2 * mpc.horizon)
        held = myopic.solve(X0, GOAL, initial_guess=level, breakaway=True)
        assert held.success and held.breakaway == "lost"
        assert abs(held.X[-1, 0] - GOAL[0]) == pytest.approx(0.002, abs=1e-5)
        moved = mpc.solve(X0, GOAL, initial_guess=level, breakaway=True)
        assert moved.success and moved.breakaway == "won"
        assert abs(moved.X[-1, 0] - GOAL[0]) < 5e-4
        assert moved.cost > held.cost  # (dearer over one horizon)
        assert moved.cost == pytest.approx(mpc.objective(moved.U))
        # The end-game objective is the longer future's for the whole solve.
        end_game = mpc.solve(X0, GOAL, initial_guess=moved.decision_variables, end_game=True)
        assert end_game.success and abs(end_game.X[-1, 0] - GOAL[0]) < 5e-4
        assert mpc.solve(X0, GOAL, initial_guess=moved.decision_variables).cost < end_game.cost


def test_cost_gaps_are_relative_excess():
    from dart_drake.evaluation.benchmarks import cost_gaps
    gaps = cost_gaps([1.1, math.nan, 2.0], [1.0, 2.0, 2.0])
    np.testing.assert_allclose(gaps[[0, 2]], [0.1, 0.0], rtol=1e-12)
    assert math.isnan(gaps[1])


def _gimbal(duration=0.6, **mpc):
    from dart_drake.scenario import LoadScenario
    scenario = LoadScenario("default")
    scenario.station = "gimbal"
    scenario.duration = duration
    scenario.mpc = dataclasses.replace(scenario.mpc, **mpc)
    return scenario


def test_plan_quality_measures_the_mpcs_plans_against_a_converged_drake_reference():
    """The default run's bench check (the CasADi pairings are the slow test below): the
    replayed plans are within the MPC's tolerances of a tight Drake solve."""
    from dart_drake.episode import run_episode
    from dart_drake.evaluation.benchmarks import mpc_plan_quality
    scenario = _gimbal()
    result = mpc_plan_quality(scenario, run_episode(scenario, "pmpc"), max_states=20,
                              casadi=False)
    assert result["compared_states"] == 11  # every warm instant of the episode
    assert result["drake_replay_failures"] == 0 and result["drake_tight_failures"] == 0
    # The reference is the lower of the two costs at each instant: the gaps are >= 0 and
    # the tight solve's gap is the reference's (0) or within its own tolerance of it. The
    # instants after the cold start stop at the iteration budget (measured gaps 0.03-0.05
    # at three of the first four): the median is over the whole episode.
    assert 0.0 <= result["cost_gap_median"] <= 0.01
    assert result["cost_gap_median"] <= result["cost_gap_p90"] <= 0.1
    assert 0.0 <= result["drake_tight_cost_gap_median"] <= 1e-4
    assert result["cost_gap_median"] == result["drake_replay_cost_gap_median"]
    # The numpy backend solves the same instants from the same starts: the same plans to
    # rounding (the same gaps to 1e-6), every evaluation dearer than the compiled one's.
    assert result["rollout_backend"] == "numba"
    assert result["drake_numpy_failures"] == 0
    assert result["drake_numpy_cost_gap_median"] == pytest.approx(
        result["cost_gap_median"], abs=1e-6)
    assert (result["drake_numpy_model_ms_per_evaluation"]
            > result["drake_replay_model_ms_per_evaluation"] > 0.0)


@pytest.mark.slow
def test_bench_mpc_measures_plans_against_converged_references():
    pytest.importorskip("casadi")
    from dart_drake.evaluation.benchmarks import CASADI_CONFIGS, bench_mpc
    result = bench_mpc(_gimbal(), seconds=0.6, max_states=5)
    n = result["compared_states"]
    assert n == 4  # 12 solves in 0.6 s, the first (cold) one only seeds the chain
    for key in ("drake_ms_median", "drake_ms_p99", "loop_realtime_factor",
                "drake_replay_ms_median", "cost_gap_median", "cost_gap_p90"):
        assert isinstance(result[key], float), (key, result)
    assert result["drake_ms_max"] >= result["drake_ms_p99"] >= result["drake_ms_median"] > 0.0
    assert result["drake_solves"] == 12
    # 0.6 s: no solve after the start-up second.
    assert math.isnan(result["drake_ms_p99_after_start"])
    assert math.isnan(result["drake_ms_max_after_start"])
    assert (result["drake_evaluations_max"] >= result["drake_evaluations_p99"]
            >= result["drake_evaluations_median"] >= 1.0)
    assert 0.0 <= result["cost_gap_median"] <= result["cost_gap_p90"]
    # The references are converged (the tight solvers agree to 1e-3; measured <= 5e-5: their
    # quasi-Newton and exact-Hessian end games stop at slightly different points), and the
    # MPC's plans, these being the transient after the start where solves stop at the
    # iteration budget (measured gaps 0.03-0.05), within 10 % of them.
    assert result["drake_tight_cost_gap_median"] <= 1e-3
    assert result["casadi_exact_mumps_tight_cost_gap_median"] <= 1e-3
    assert result["cost_gap_p90"] <= 0.1
    for name, *_ in CASADI_CONFIGS:
        assert 0 <= result[f"{name}_failures"] <= n
        assert result[f"ratio_drake_replay_to_{name}"] == pytest.approx(
            result["drake_replay_ms_median"] / result[f"{name}_ms_median"])


def test_solve_times_after_the_start_leave_out_the_first_second():
    from dart_drake.evaluation.benchmarks import solve_time_figures
    t = [0.0, 0.05, 0.95, 1.0, 1.05, 2.0]
    ms = [120.0, 22.0, 30.0, 3.0, 5.0, 4.0]
    got = solve_time_figures(t, ms)
    assert got["drake_ms_max_after_start"] == 5.0
    assert got["drake_ms_p99_after_start"] == pytest.approx(float(np.percentile([3, 5, 4], 99)))
    assert got["drake_ms_p99_after_start"] == pytest.approx(4.98)
    assert solve_time_figures(t, ms, start=0.0)["drake_ms_max_after_start"] == 120.0
    empty = solve_time_figures([0.0, 0.5], [1.0, 2.0])
    assert math.isnan(empty["drake_ms_p99_after_start"])
    assert math.isnan(empty["drake_ms_max_after_start"])


def test_plan_quality_counts_limit_stops_and_their_plans_are_worse():
    """With one Ipopt iteration allowed, every replayed solve stops at the limit (counted,
    not a failure: its plan is executed) and lands farther from the reference than the
    MPC's own options do; the tight reference still converges."""
    from dart_drake.episode import run_episode
    from dart_drake.evaluation.benchmarks import mpc_plan_quality
    scenario = _gimbal()
    log = run_episode(scenario, "pmpc")
    default = mpc_plan_quality(scenario, log, max_states=5, casadi=False)
    starved = mpc_plan_quality(_gimbal(ipopt_max_iter=1, cold_start_rounds=1), log,
                               max_states=5, casadi=False)
    assert not any(key.startswith("casadi") for key in starved)
    assert starved["compared_states"] == default["compared_states"] == 4
    assert starved["drake_replay_limit_stops"] == 4 and starved["drake_replay_failures"] == 0
    # Measured: 0.32 against 0.03.
    assert starved["cost_gap_median"] > max(5 * default["cost_gap_median"], 1e-4)
    assert starved["drake_tight_failures"] == 0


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
        """mu 0.2: stiction holds the cube once it is near the goal (measured 1.5 mm: a
        break-away pulse to close the rest would cost more tilt than the error it removes
        at these weights; solve() without ``breakaway``)."""
        model = PhysicsObjectTrayModel(PhysicsModelConfig(shape="cube", mass=1.0, friction=0.2))
        mpc = TrayTiltMpc(model, config_for_tests())
        errors, fails = closed_loop(mpc, model, GOAL, T=3.5)
        steps_per_s = int(round(1.0 / mpc.config.time_step))
        assert np.all(errors[int(1.5 * steps_per_s) - 1:] < 2e-3), errors[::steps_per_s // 4]
        assert np.ptp(errors[int(2.5 * steps_per_s):]) < 1e-5  # at rest: held by stiction
        assert fails <= 3


class TestLeafSystem:
    def test_ports(self, cube_mpc):
        N = cube_mpc.horizon
        inputs = {cube_mpc.get_input_port(i).get_name(): cube_mpc.get_input_port(i).size()
                  for i in range(cube_mpc.num_input_ports())}
        outputs = {cube_mpc.get_output_port(i).get_name(): cube_mpc.get_output_port(i).size()
                   for i in range(cube_mpc.num_output_ports())}
        assert inputs == {"object_state": 8, "goal": 2, "parameters": 6}
        assert outputs == {"tilt_command": 2, "planned_trajectory": (N + 1) * 8, "status": 7}
        assert STATUS_FIELDS[:5] == ("status_code", "solve_time_ms", "consecutive_failures",
                                     "total_failures", "num_solves")
        assert status_index("limit_stops") == 5 and status_index("evaluations") == 6

    def test_outputs_hold_the_last_solve(self, cube_mpc):
        mpc = cube_mpc
        period = mpc.config.resolved_period()
        context = mpc.CreateDefaultContext()
        X0 = np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        mpc.GetInputPort("object_state").FixValue(context, X0)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        out = lambda name: mpc.GetOutputPort(name).Eval(context)  # noqa: E731
        np.testing.assert_array_equal(out("tilt_command"), [0.0, 0.0])
        np.testing.assert_array_equal(out("status"), np.zeros(7))

        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(0.5 * period)  # the update at t = 0
        first = mpc.solve(X0, GOAL, None, np.zeros(2))
        assert first.success
        np.testing.assert_allclose(out("tilt_command"), first.U[0], atol=1e-12)
        np.testing.assert_allclose(out("planned_trajectory"), first.X.reshape(-1), atol=1e-12)
        status = out("status")
        assert status[0] == STATUS_OK and status[1] > 0.0
        np.testing.assert_array_equal(status[2:6], [0, 0, 1, int(first.stopped_by_limit)])
        assert status[6] == first.evaluations

        # Held: a new input changes nothing until the next update.
        X1 = X0 + np.array([0.002, 0, 0.01, 0, 0, 0.01, 0, 0])
        mpc.GetInputPort("object_state").FixValue(context, X1)
        np.testing.assert_allclose(out("tilt_command"), first.U[0], atol=1e-12)

        simulator.AdvanceTo(1.5 * period)  # the update at t = period, warm-started
        # (The object moves: no break-away pulse is tried.)
        assert mpc.stuck_axes(X1, GOAL).tolist() == [False, False]
        assert mpc.stuck_axes(X1 * [1, 1, 0, 0, 1, 1, 1, 1], GOAL).tolist() == [True, True]
        second = mpc.solve(X1, GOAL, None, first.U[0],
                           initial_guess=mpc.shifted_guess(first.decision_variables, 1),
                           breakaway=True)
        assert second.breakaway == ""
        np.testing.assert_allclose(out("tilt_command"), second.U[0], atol=1e-12)
        np.testing.assert_array_equal(out("status")[[0, 2, 3, 4]], [STATUS_OK, 0, 0, 2])

    def test_breakaway_is_not_repeated_until_the_object_moves_or_the_goal_changes(self):
        """The object held 6 mm short (the input fixed): the first warm update tries a pulse
        and records it (the last state group: flag, x, y, t, goal, updates, t won, U); a
        solve that lost at its iteration limit continues from its iterate while updates <
        the configured number; then the gate stays shut while the object does not move,
        also once it moves but ends no closer or less than 10 % of the distance closer; it
        opens when it ends closer by more, and for a new goal. (The rule for every pulse,
        lost or won: ``breakaway_retry_lost`` off; on, its own test below.)"""
        mpc = TrayTiltMpc(make_model("cube", friction=0.2),
                          config_for_tests(breakaway_max_iter=1, breakaway_updates=3,
                                           breakaway_retry_lost=False))
        period, N = mpc.config.resolved_period(), mpc.horizon
        context = mpc.CreateDefaultContext()
        X0 = np.array([0.094, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        mpc.GetInputPort("object_state").FixValue(context, X0)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        record = lambda: context.get_discrete_state(  # noqa: E731
            context.num_discrete_state_groups() - 1).get_value().copy()
        calls = []  # (breakaway, breakaway_start) of every update's solve
        solve = mpc.solve
        mpc.solve = lambda *a, breakaway=False, breakaway_start=None, **k: (  # noqa: E731
            calls.append((breakaway, breakaway_start))
            or solve(*a, breakaway=breakaway, breakaway_start=breakaway_start, **k))
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(0.5 * period)  # cold: its guesses include the pulses
        previous = record()
        np.testing.assert_array_equal(previous, np.r_[np.zeros(7), -1.0, np.zeros(2 * N)])
        # Warm, stuck: a pulse is tried; with one iteration it loses at the limit and
        # continues at the next two updates from its iterate, from where it was tried.
        for k in (1, 2, 3):
            simulator.AdvanceTo((k + 0.5) * period)
            r = record()
            np.testing.assert_allclose(r[:6], np.r_[1.0, X0[0:2], period, GOAL], atol=1e-12)
            assert calls[k][0] is True
            if k > 1:
                np.testing.assert_array_equal(calls[k][1], previous[8:])
            assert r[6] == (k if k < 3 else 0)
            assert r[7] == -1.0  # no pulse won
            assert np.any(r[8:] != 0) == (k < 3)
            previous = r
        simulator.AdvanceTo(mpc.config.breakaway_cooldown + 5.5 * period)
        assert not any(b for b, _ in calls[4:])  # held: not tried again
        # Moved 4 mm, but away from the goal: still shut.
        mpc.GetInputPort("object_state").FixValue(context, X0 - [0.004, 0, 0, 0, 0, 0, 0, 0])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert not any(b for b, _ in calls[n:])
        # 0.55 mm closer (moved, but 9 % of the 6 mm: less than breakaway_min_progress): shut.
        assert mpc.config.breakaway_min_progress == 0.1
        mpc.GetInputPort("object_state").FixValue(context, X0 + [55e-5, 0, 0, 0, 0, 0, 0, 0])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert not any(b for b, _ in calls[n:])
        # 3 mm closer than where it was tried: open.
        mpc.GetInputPort("object_state").FixValue(context, X0 + [0.003, 0, 0, 0, 0, 0, 0, 0])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + period)
        assert calls[n][0] is True and calls[n][1] is None
        # A new goal opens the gate at once (whether a pulse is then needed is the plan's).
        mpc.GetInputPort("goal").FixValue(context, np.array([0.094, 0.05]))
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + period)
        assert [b for b, _ in calls[n:]] == [True]

    @pytest.mark.parametrize("retry_lost", [True, False])
    def test_a_lost_pulse_is_tried_again_once_the_object_has_moved(self, retry_lost):
        """``breakaway_retry_lost``: the mu 0.2 cube held 6 mm short, its pulse lost at the
        iteration limit (outcome 0 recorded); held, the gate stays shut either way; moved
        4 mm away from the goal (no closer) it opens after the cooldown only with the
        option. A pulse that won (the mu 0.25 cube 2 mm short, outcome 1) and left the
        object no closer keeps the gate shut with the option too."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.2), config_for_tests(
            breakaway_max_iter=1, breakaway_updates=1, breakaway_retry_lost=retry_lost))
        period, cooldown = mpc.config.resolved_period(), mpc.config.breakaway_cooldown
        groups = mpc.CreateDefaultContext().num_discrete_state_groups()

        def start(mpc, x):
            context = mpc.CreateDefaultContext()
            mpc.GetInputPort("object_state").FixValue(context, np.r_[x, np.zeros(7)])
            mpc.GetInputPort("goal").FixValue(context, GOAL)
            calls = []  # breakaway flag of every update's solve
            solve = mpc.solve
            mpc.solve = lambda *a, breakaway=False, **k: (  # noqa: E731
                calls.append(breakaway) or solve(*a, breakaway=breakaway, **k))
            return context, Simulator(mpc, context), calls

        outcome = lambda context: context.get_discrete_state(  # noqa: E731
            groups - 3).get_value()[0]
        context, simulator, calls = start(mpc, 0.094)
        simulator.AdvanceTo(1.5 * period)  # cold, then the first warm update's pulse
        assert len(calls) == 2 and calls[1] and outcome(context) == 0.0
        simulator.AdvanceTo(period + cooldown + 2.5 * period)
        assert not any(calls[2:])  # held: shut
        mpc.GetInputPort("object_state").FixValue(context, np.r_[0.090, np.zeros(7)])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert calls[n:] == ([True, False] if retry_lost else [False, False])

        won = TrayTiltMpc(make_model("cube", friction=0.25),
                          config_for_tests(breakaway_retry_lost=retry_lost))
        context, simulator, calls = start(won, GOAL[0] - 0.002)
        simulator.AdvanceTo(1.5 * period)
        assert len(calls) == 2 and calls[1] and outcome(context) == 1.0
        simulator.AdvanceTo(period + cooldown + 2.5 * period)
        won.GetInputPort("object_state").FixValue(context, np.r_[GOAL[0] - 0.004, np.zeros(7)])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert calls[n:] == [False, False]

    @pytest.mark.parametrize("retry_overshoot", [True, False])
    def test_a_pulse_that_overshot_is_followed_once_per_goal(self, retry_overshoot):
        """``breakaway_retry_overshoot``: the mu 0.25 cube held 2 mm short, its pulse won;
        moved to 3 mm past the goal (no closer), the gate opens after the cooldown only with
        the option, and that pulse (it wins too) is counted; moved past again, to 4 mm
        short, the gate stays shut; a new goal resets the count."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.25),
                          config_for_tests(breakaway_retry_overshoot=retry_overshoot))
        period, cooldown = mpc.config.resolved_period(), mpc.config.breakaway_cooldown
        context = mpc.CreateDefaultContext()
        groups = context.num_discrete_state_groups()
        outcome = lambda: context.get_discrete_state(  # noqa: E731
            groups - 3).get_value().copy()
        at = lambda x: mpc.GetInputPort("object_state").FixValue(  # noqa: E731
            context, np.r_[x, np.zeros(7)])
        at(GOAL[0] - 0.002)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        calls = []  # breakaway flag of every update's solve
        solve = mpc.solve
        mpc.solve = lambda *a, breakaway=False, **k: (  # noqa: E731
            calls.append(breakaway) or solve(*a, breakaway=breakaway, **k))
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(1.5 * period)
        assert len(calls) == 2 and calls[1]
        np.testing.assert_array_equal(outcome(), [1.0, 0.0])
        simulator.AdvanceTo(period + cooldown + 2.5 * period)
        at(GOAL[0] + 0.003)
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        if not retry_overshoot:
            assert calls[n:] == [False, False]
            np.testing.assert_array_equal(outcome(), [1.0, 0.0])
            return
        assert calls[n:] == [True, False]
        np.testing.assert_array_equal(outcome(), [1.0, 1.0])  # won, counted
        simulator.AdvanceTo(context.get_time() + cooldown)
        at(GOAL[0] - 0.004)
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert calls[n:] == [False, False]
        mpc.GetInputPort("goal").FixValue(context, GOAL + [0.0, 0.02])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + period)
        assert calls[n:] == [True]
        assert outcome()[1] == 0.0

    @pytest.mark.parametrize("retry_change", [0.05, 0.0])
    def test_a_pulse_is_tried_again_once_the_parameters_change(self, retry_change):
        """The mu 0.2 cube held 6 mm short, the parameters input fixed: after the first
        pulse the gate stays shut while the parameters stay (PMPC's case) and when mu moves
        by 3 % (less than ``breakaway_retry_change``); once mu has moved by 20 % (an
        adaptive model a failed pulse taught a higher friction) the next update tries a
        pulse from where the object is and records the parameters it used; then the gate
        is shut again while they stay. With ``breakaway_retry_change`` 0 it stays shut."""
        model = make_model("cube", friction=0.2)
        mpc = TrayTiltMpc(model, config_for_tests(breakaway_max_iter=1, breakaway_updates=1,
                                                  breakaway_retry_change=retry_change))
        period = mpc.config.resolved_period()
        context = mpc.CreateDefaultContext()
        X0 = np.array([0.094, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        P0 = model.nominal_parameters()
        mpc.GetInputPort("object_state").FixValue(context, X0)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        mpc.GetInputPort("parameters").FixValue(context, P0)
        groups = context.num_discrete_state_groups()
        record = lambda: context.get_discrete_state(groups - 1).get_value().copy()  # noqa: E731
        tried_with = lambda: context.get_discrete_state(  # noqa: E731
            groups - 2).get_value()[1:-1].copy()
        calls = []  # breakaway flag of every update's solve
        solve = mpc.solve
        mpc.solve = lambda *a, breakaway=False, **k: (  # noqa: E731
            calls.append(breakaway) or solve(*a, breakaway=breakaway, **k))
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(1.5 * period)  # cold, then the first warm update's pulse
        assert len(calls) == 2 and calls[1] is True
        np.testing.assert_array_equal(tried_with(), P0)
        assert record()[3] == pytest.approx(period)
        cooldown = mpc.config.breakaway_cooldown
        simulator.AdvanceTo(period + cooldown + 2.5 * period)
        assert not any(calls[2:])  # held, the same parameters: shut
        P1 = P0.copy()
        P1[0] *= 1.03
        mpc.GetInputPort("parameters").FixValue(context, P1)
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert not any(calls[n:])  # 3 %: shut
        P2 = P0.copy()
        P2[0] *= 1.2
        mpc.GetInputPort("parameters").FixValue(context, P2)
        n, t = len(calls), context.get_time()
        simulator.AdvanceTo(t + 2 * period)
        if retry_change == 0.0:
            assert not any(calls[n:])
            np.testing.assert_array_equal(tried_with(), P0)
            return
        assert calls[n:] == [True, False]  # tried once, with the new parameters
        np.testing.assert_array_equal(tried_with(), P2)
        assert t < record()[3] <= t + period  # a new sequence, from here and now
        np.testing.assert_allclose(record()[1:3], X0[0:2], atol=1e-12)
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + cooldown + 2 * period)
        assert not any(calls[n:])  # held with them: shut again

    @pytest.mark.parametrize("rest_speed", [1e-3, 0.0])
    def test_a_pulse_lost_while_moving_is_tried_again_once_the_object_rests(self, rest_speed):
        """The mu 0.2 cube 6 mm short, moving at 3 mm/s (slower than
        ``breakaway_max_speed``, the input fixed): the first warm update's pulse loses and
        records the speed; the gate stays shut after the cooldown while it moves, opens once
        for one update when it is at 0.5 mm/s (below ``breakaway_rest_speed``), and is shut
        again after that pulse, tried at rest. With ``breakaway_rest_speed`` 0 it stays
        shut."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.2),
                          config_for_tests(breakaway_max_iter=1, breakaway_updates=1,
                                           breakaway_rest_speed=rest_speed))
        period, cooldown = mpc.config.resolved_period(), mpc.config.breakaway_cooldown
        assert mpc.config.breakaway_max_speed == 5e-3
        context = mpc.CreateDefaultContext()
        moving = np.array([0.094, 0.0, 0.003, 0.0, 0.0, 0.0, 0.0, 0.0])
        mpc.GetInputPort("object_state").FixValue(context, moving)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        groups = context.num_discrete_state_groups()
        tried_at_speed = lambda: context.get_discrete_state(  # noqa: E731
            groups - 2).get_value()[-1]
        calls, outcomes = [], []
        solve = mpc.solve

        def spy(*a, breakaway=False, **k):
            calls.append(breakaway)
            solution = solve(*a, breakaway=breakaway, **k)
            outcomes.append(solution.breakaway)
            return solution

        mpc.solve = spy
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(1.5 * period)  # cold, then the first warm update's pulse
        assert len(calls) == 2 and calls[1] is True and outcomes[1] == "lost"
        assert tried_at_speed() == pytest.approx(0.003)
        simulator.AdvanceTo(period + cooldown + 2.5 * period)
        assert not any(calls[2:])  # held, still moving: shut
        mpc.GetInputPort("object_state").FixValue(context, moving * [1, 1, 0.5 / 3, 1, 1, 1,
                                                                     1, 1])
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        if rest_speed == 0.0:
            assert not any(calls[n:]) and tried_at_speed() == pytest.approx(0.003)
            return
        assert calls[n:] == [True, False]  # once, at rest
        assert tried_at_speed() == pytest.approx(5e-4)
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + cooldown + 2 * period)
        assert not any(calls[n:])  # tried at rest: shut again

    @pytest.mark.parametrize("first_try", [True, False])
    def test_a_continued_pulse_keeps_the_record_of_its_first_try(self, first_try):
        """The mu 0.2 cube 6 mm short at 3 mm/s: the pulse loses at its iteration limit
        and is continued (``breakaway_updates`` 3) while the object slows to 0.5 mm/s in
        place. With ``breakaway_record_first_try`` the record keeps 3 mm/s, and once the
        cooldown has passed a new pulse is tried (and continued) at rest, then the gate
        shuts; off, the continued updates overwrite the record with 0.5 mm/s and the gate
        stays shut."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.2),
                          config_for_tests(breakaway_max_iter=1, breakaway_updates=3,
                                           breakaway_rest_speed=1e-3,
                                           breakaway_record_first_try=first_try))
        period, cooldown = mpc.config.resolved_period(), mpc.config.breakaway_cooldown
        context = mpc.CreateDefaultContext()
        moving = np.array([0.094, 0.0, 0.003, 0.0, 0.0, 0.0, 0.0, 0.0])
        resting = moving * [1, 1, 0.5 / 3, 1, 1, 1, 1, 1]
        mpc.GetInputPort("object_state").FixValue(context, moving)
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        groups = context.num_discrete_state_groups()
        tried_at_speed = lambda: context.get_discrete_state(  # noqa: E731
            groups - 2).get_value()[-1]
        record = lambda: context.get_discrete_state(  # noqa: E731
            groups - 1).get_value()
        calls, starts, outcomes = [], [], []
        solve = mpc.solve

        def spy(*a, breakaway=False, breakaway_start=None, **k):
            calls.append(breakaway)
            starts.append(breakaway_start is not None)
            solution = solve(*a, breakaway=breakaway, breakaway_start=breakaway_start, **k)
            outcomes.append(solution.breakaway)
            return solution

        mpc.solve = spy
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(1.5 * period)  # cold, then the first warm update's pulse
        assert len(calls) == 2 and outcomes == ["", "lost"] and record()[6] == 1
        assert tried_at_speed() == pytest.approx(0.003)
        mpc.GetInputPort("object_state").FixValue(context, resting)
        simulator.AdvanceTo(3.5 * period)  # continued twice, the object at rest in place
        assert calls[2:] == [True, True] and starts[2:] == [True, True]
        assert outcomes[2:] == ["lost", "lost"] and record()[6] == 0  # the sequence ended
        assert tried_at_speed() == pytest.approx(0.003 if first_try else 5e-4)
        n = len(calls)
        simulator.AdvanceTo(period + cooldown + 2.5 * period)
        if not first_try:
            assert not any(calls[n:])  # at rest, as recorded: shut
            return
        i = n + calls[n:].index(True)  # tried again, at rest: a new pulse, then continued
        assert calls[i:] == [True] * 3 and starts[i:] == [False, True, True]
        assert tried_at_speed() == pytest.approx(5e-4)
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + cooldown + 2 * period)
        assert not any(calls[n:])  # tried at rest: shut again

    @pytest.mark.parametrize("retry_change", [0.05, 0.0])
    def test_a_pulse_is_tried_again_once_it_would_be_judged_as_an_end_game(self,
                                                                           retry_change):
        """A pulse tried 10.5 mm short (beyond ``breakaway_hold_radius``: judged over the
        horizon); the object then moves to 9.8 mm, inside the radius but less than
        ``breakaway_min_progress`` closer: a pulse is tried once more, now judged over the
        longer future, and the record says so; at 9.3 mm (still too little progress) the
        gate is shut again. With ``breakaway_retry_change`` 0 it stays shut. (The pulse
        loses at its iteration limit: ``breakaway_retry_lost`` off, which would retry it.)"""
        model = make_model("cube", friction=0.2)
        mpc = TrayTiltMpc(model, config_for_tests(breakaway_max_iter=1, breakaway_updates=1,
                                                  breakaway_retry_change=retry_change,
                                                  breakaway_retry_lost=False))
        period, cooldown = mpc.config.resolved_period(), mpc.config.breakaway_cooldown
        assert mpc.config.breakaway_hold_radius == 0.01
        context = mpc.CreateDefaultContext()
        at = lambda e: np.array([GOAL[0] - e, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # noqa: E731
        mpc.GetInputPort("object_state").FixValue(context, at(0.0105))
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        groups = context.num_discrete_state_groups()
        judged_near = lambda: context.get_discrete_state(  # noqa: E731
            groups - 2).get_value()[0]
        calls = []
        solve = mpc.solve
        mpc.solve = lambda *a, breakaway=False, **k: (  # noqa: E731
            calls.append(breakaway) or solve(*a, breakaway=breakaway, **k))
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(1.5 * period)
        assert len(calls) == 2 and calls[1] is True and judged_near() == 0.0
        simulator.AdvanceTo(period + cooldown + 1.5 * period)
        mpc.GetInputPort("object_state").FixValue(context, at(0.0098))
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        if retry_change == 0.0:
            assert not any(calls[n:]) and judged_near() == 0.0
            return
        assert calls[n:] == [True, False] and judged_near() == 1.0
        simulator.AdvanceTo(context.get_time() + cooldown)
        mpc.GetInputPort("object_state").FixValue(context, at(0.0093))
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + 2 * period)
        assert not any(calls[n:])

    def test_a_won_pulse_plays_out_under_its_objective_for_one_horizon(self):
        """The mu 0.25 cube held 2 mm short (the input fixed): the first warm update's pulse
        wins and records its time; the updates of the next horizon (N knots) solve with
        ``end_game``, the later ones without; a new goal ends it at once."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.25), config_for_tests())
        period, N = mpc.config.resolved_period(), mpc.horizon
        span = N * mpc.config.time_step
        calls = []  # (time, breakaway, end_game) of every update's solve
        solve = mpc.solve
        mpc.solve = lambda *a, breakaway=False, end_game=False, **k: (  # noqa: E731
            calls.append((context.get_time(), breakaway, end_game))
            or solve(*a, breakaway=breakaway, end_game=end_game, **k))

        def start():
            context = mpc.CreateDefaultContext()
            mpc.GetInputPort("object_state").FixValue(
                context, np.array([GOAL[0] - 0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
            mpc.GetInputPort("goal").FixValue(context, GOAL)
            calls.clear()
            return context, Simulator(mpc, context)

        context, simulator = start()
        simulator.AdvanceTo(1.5 * period)
        record = context.get_discrete_state(context.num_discrete_state_groups() - 1)
        assert calls[1][1:] == (True, False)
        assert record.get_value()[7] == pytest.approx(period)  # won at the first warm update
        simulator.AdvanceTo(period + span + 2.5 * period)
        assert len(calls) == N + 4
        for t, _, end_game in calls[2:]:
            assert end_game == (t - period < span - 1e-9), t
        context, simulator = start()
        simulator.AdvanceTo(period + 0.5 * span)
        assert calls[-1][2] is True
        mpc.GetInputPort("goal").FixValue(context, np.array([0.094, 0.05]))
        n = len(calls)
        simulator.AdvanceTo(context.get_time() + period)
        assert [e for _, _, e in calls[n:]] == [False]

    def test_a_pulse_far_from_the_goal_is_not_an_end_game(self):
        """Held 30 mm short (beyond ``breakaway_hold_radius``): the pulse wins over the
        horizon alone, and no later update solves with ``end_game``."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.25), config_for_tests())
        period = mpc.config.resolved_period()
        assert mpc.config.breakaway_hold_radius == 0.01
        context = mpc.CreateDefaultContext()
        mpc.GetInputPort("object_state").FixValue(
            context, np.array([GOAL[0] - 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        calls, outcomes = [], []
        solve = mpc.solve

        def spy(*a, end_game=False, **k):
            calls.append(end_game)
            solution = solve(*a, end_game=end_game, **k)
            outcomes.append(solution.breakaway)
            return solution

        mpc.solve = spy
        Simulator(mpc, context).AdvanceTo(4.5 * period)
        assert "won" in outcomes  # (measured: at the third warm update, continuing)
        record = context.get_discrete_state(context.num_discrete_state_groups() - 1)
        assert record.get_value()[7] == -1.0
        assert not any(calls)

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
            # status, solve_ms, consecutive, total, solves, limit stops, evaluations; command
            ([STATUS_FALLBACK, 0.0, 1, 1, 2, 0, 0], good.U[1]),
            ([STATUS_FALLBACK, 0.0, 2, 2, 3, 0, 0], good.U[2]),
            ([STATUS_SAFE, 0.0, 3, 3, 4, 0, 0], np.zeros(2)),
            ([STATUS_SAFE, 0.0, 4, 4, 5, 0, 0], np.zeros(2)),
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


class TestServoLimitedBreakaway:
    """The default pulse on the closed loop's model: the servo limited to the tilt shaper's
    1 rad/s and 40 rad/s^2 (`ObjectTrayModel.with_servo_limits`)."""

    @staticmethod
    def _mpc(friction, **kwargs):
        model = make_model("cylinder", friction=friction).with_servo_limits(1.0, 40.0)
        config = TrayTiltMpcConfig(ipopt_max_cpu_time=3.0, ipopt_max_cpu_time_cold=6.0,
                                   **kwargs)
        return TrayTiltMpc(model, config)

    def test_the_default_pulse_guess_reaches_the_friction_angle_of_mu_0_2(self):
        """The guess's modelled tilt: 0.23 rad in 5 knots, past atan(0.2) = 0.197 rad; in
        the 3 knots tuned for the linear servo only 0.16. Short of atan(0.25) = 0.245 rad,
        which 6 knots pass (0.27 rad): docs/mpc.md, "A pulse that is not one"."""
        X0, goal = np.r_[0.1, np.zeros(7)], np.array([0.11, 0.0])
        tilts = {}
        for steps in (5, 3, 6):
            mpc = self._mpc(0.25) if steps == 5 else self._mpc(0.25, breakaway_steps=steps)
            guess = mpc.feasible_commands(mpc.breakaway_guess(X0, goal, None, (True, False)),
                                          np.zeros(2))
            X, params = X0, mpc.effective_parameters(None)
            pitch = []
            for u in guess.reshape(-1, 2):
                X = np.asarray(mpc.model.discrete_step(X, u, params, 0.05, "rk4"), float)
                pitch.append(X[5])
            tilts[steps] = max(pitch)
        assert tilts[5] > math.atan(0.2) > tilts[3]
        assert tilts[6] > math.atan(0.25) > tilts[5]
        assert tilts[5] == pytest.approx(0.229, abs=1e-3)
        assert tilts[6] == pytest.approx(0.2685, abs=1e-3)

    def test_the_default_pulse_slides_a_stuck_cylinder_to_its_goal(self):
        """The closed loop's MPC (`MakeMpcPlanModel`, `mpc_config` of the default scenario)
        for a 1 kg cylinder at mu 0.25, held 7 mm short along its axis with the tray level
        (a state of a closed-loop episode, docs/mpc.md): the default pulse wins and ends
        the plan within 1 mm; the 3-knot pulse wins too but leaves it 4.9 mm short."""
        from dart_drake.controllers import MakeMpcModel, MakeMpcPlanModel, mpc_config
        from dart_drake.scenario import LoadScenario
        scenario = LoadScenario("default")
        scenario.object.shape, scenario.object.mass, scenario.object.friction = (
            "cylinder", 1.0, 0.25)
        model = MakeMpcPlanModel(scenario, MakeMpcModel(scenario, "pmpc"))
        X0 = np.array([0.10112, 0.019696, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        goal = np.array([0.10808668, 0.01969499])
        ends = {}
        for steps in (5, 3):
            config = dataclasses.replace(mpc_config(scenario), breakaway_steps=steps,
                                         ipopt_max_cpu_time=3.0)
            mpc = TrayTiltMpc(model, config)
            sol = mpc.solve(X0, goal, initial_guess=np.zeros(2 * mpc.horizon), breakaway=True)
            assert sol.success and sol.breakaway == "won"
            ends[steps] = float(np.hypot(*(sol.X[-1, :2] - goal)))
        assert mpc_config(scenario).breakaway_steps == 5
        assert ends[5] < 1e-3 < 4e-3 < ends[3]


class TestHeldIsNotAPulse:
    """With ``breakaway_require_motion``, a break-away solve that ends cheaper than the
    warm plan but leaves the object where it is (in the model) is a better solve, not a
    pulse (outcome "held"): it does not close the gate. The state is a closed-loop
    episode's (docs/mpc.md, "A pulse that is not one"): a 1 kg cube at mu 0.25 at rest
    6.6 mm short along +y, the tray still at +0.18 rad roll and coming back, so no pulse
    towards the goal reaches the friction angle in time."""

    GOAL = np.array([0.0486, 0.0682])

    @staticmethod
    def _mpc(require_motion=True):
        from dart_drake.controllers import MakeMpcModel, MakeMpcPlanModel, mpc_config
        from dart_drake.scenario import LoadScenario
        scenario = LoadScenario("default")
        scenario.object.shape, scenario.object.mass, scenario.object.friction = (
            "cube", 1.0, 0.25)
        model = MakeMpcPlanModel(scenario, MakeMpcModel(scenario, "pmpc"))
        assert mpc_config(scenario).breakaway_require_motion is False  # the default
        return TrayTiltMpc(model, dataclasses.replace(
            mpc_config(scenario), ipopt_max_cpu_time=3.0,
            breakaway_require_motion=require_motion))

    @staticmethod
    def _state(roll, roll_rate):
        return np.array([0.0495, 0.0616, 0.0, 0.0, roll, 0.006, roll_rate, 0.0])

    def test_a_cheaper_plan_that_leaves_the_object_is_held_and_from_level_a_pulse_wins(self):
        mpc = self._mpc()
        for roll, rate, outcome in ((0.18, -0.235, "held"), (0.0, 0.0, "won")):
            X0, u_prev = self._state(roll, rate), np.array([0.8 * roll, 0.006])
            guess = mpc.feasible_commands(np.tile(u_prev, mpc.horizon), u_prev)
            sol = mpc.solve(X0, self.GOAL, u_prev=u_prev, initial_guess=guess, breakaway=True)
            moved = float(np.hypot(*(sol.X[-1, :2] - X0[:2])))
            assert sol.success and sol.breakaway == outcome, (roll, sol.breakaway)
            if outcome == "held":
                assert moved < 0.5 * mpc.config.breakaway_min_error
                assert sol.cost < mpc.objective(guess)  # cheaper than the warm plan
            else:
                assert np.hypot(*(sol.X[-1, :2] - self.GOAL)) < 2e-3
        # Off (the default), the same cheaper plan that leaves the object counts as a pulse.
        off = self._mpc(require_motion=False)
        X0, u_prev = self._state(0.18, -0.235), np.array([0.144, 0.006])
        guess = off.feasible_commands(np.tile(u_prev, off.horizon), u_prev)
        sol = off.solve(X0, self.GOAL, u_prev=u_prev, initial_guess=guess, breakaway=True)
        assert sol.breakaway == "won"
        assert np.hypot(*(sol.X[-1, :2] - X0[:2])) < 0.5 * off.config.breakaway_min_error

    def test_a_held_outcome_leaves_the_gate_open(self):
        """The LeafSystem, the object held 6 mm short (input fixed), each break-away solve's
        outcome relabelled by a spy: while it is "held" nothing is recorded and every update
        tries again; the first "lost" is recorded and shuts the gate (the object does not
        move)."""
        mpc = TrayTiltMpc(make_model("cube", friction=0.2), config_for_tests())
        period = mpc.config.resolved_period()
        context = mpc.CreateDefaultContext()
        mpc.GetInputPort("object_state").FixValue(
            context, np.array([0.094, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        mpc.GetInputPort("goal").FixValue(context, GOAL)
        calls, label = [], ["held"]
        solve = mpc.solve

        def spy(*a, breakaway=False, **k):
            calls.append(breakaway)
            solution = solve(*a, breakaway=breakaway, **k)
            if solution.breakaway:
                solution = dataclasses.replace(solution, breakaway=label[0],
                                               breakaway_iterate=None)
            return solution

        mpc.solve = spy
        record = lambda: context.get_discrete_state(  # noqa: E731
            context.num_discrete_state_groups() - 1).get_value()[0]
        simulator = Simulator(mpc, context)
        simulator.AdvanceTo(3.5 * period)  # cold, then three warm updates, all "held"
        assert calls[1:] == [True, True, True] and record() == 0.0
        label[0] = "lost"
        simulator.AdvanceTo(4.5 * period)
        assert calls[4] is True and record() == 1.0
        simulator.AdvanceTo(4.5 * period + mpc.config.breakaway_cooldown + 2 * period)
        assert not any(calls[5:])  # recorded, held: shut


@pytest.mark.parametrize("mu, level, tilted", [(0.1, 5, 7), (0.2, 5, 9), (0.25, 6, 10)])
def test_a_pulse_sized_by_friction_passes_the_friction_angle(mu, level, tilted):
    """``breakaway_size_by_friction``: the closed loop's model (servo limits) of a 1 kg
    cube; the pulse towards +x lasts the fewest knots (at least ``breakaway_steps``, 5)
    whose modelled pitch passes atan(mu) + 0.02 rad: from a level tray 5 knots up to mu
    0.2, 6 at mu 0.25 (0.2685 rad > 0.265); from a tray at -0.18 rad pitch more. Off, 5.
    The guess holds the pulse for exactly those knots."""
    from dart_drake.controllers import MakeMpcModel, MakeMpcPlanModel, mpc_config
    from dart_drake.scenario import LoadScenario
    scenario = LoadScenario("default")
    scenario.object.shape, scenario.object.mass, scenario.object.friction = ("cube", 1.0, mu)
    model = MakeMpcPlanModel(scenario, MakeMpcModel(scenario, "pmpc"))
    config = dataclasses.replace(mpc_config(scenario), ipopt_max_cpu_time=3.0)
    assert config.breakaway_size_by_friction is False and config.breakaway_steps == 5
    sized = TrayTiltMpc(model, dataclasses.replace(config, breakaway_size_by_friction=True))
    fixed = TrayTiltMpc(model, config)
    X0, goal = np.r_[0.1, np.zeros(7)], np.array([0.11, 0.0])
    tilted_X0 = X0 + np.r_[np.zeros(5), -0.18, 0.0, 0.0]
    level_U = np.zeros((sized.horizon, 2))
    for mpc in (sized, fixed):
        mpc._set_data(X0, goal, mpc.effective_parameters(None), np.zeros(2))
    assert sized._pulse_knots(X0, level_U, np.array([0.0, 1.0])) == level
    assert sized._pulse_knots(tilted_X0, level_U, np.array([0.0, 1.0])) == tilted
    assert fixed._pulse_knots(tilted_X0, level_U, np.array([0.0, 1.0])) == 5
    pulse = sized.breakaway_guess(X0, goal).reshape(-1, 2)[:, 1]
    assert np.count_nonzero(pulse) == level and pulse[0] == pytest.approx(0.3)


class TestObjectHeadingInput:
    """A model with a ``heading`` parameter (`PhysicsModelConfig.cylinder_heading`) gives the
    MPC an ``object_heading`` input that replaces the parameters' heading entry."""

    @pytest.fixture(scope="class")
    @classmethod
    def mpc(cls):
        model = make_model("cylinder", friction=0.2, cylinder_heading=True)
        return TrayTiltMpc(model, config_for_tests())

    def _first_command(self, mpc, heading=None, params=None):
        context = mpc.CreateDefaultContext()
        mpc.GetInputPort("object_state").FixValue(context, np.zeros(8))
        mpc.GetInputPort("goal").FixValue(context, np.array([0.06, 0.08]))
        if params is not None:
            mpc.GetInputPort("parameters").FixValue(context, params)
        if heading is not None:
            mpc.GetInputPort("object_heading").FixValue(context, [heading])
        Simulator(mpc, context).AdvanceTo(0.5 * mpc.config.resolved_period())
        return mpc.GetOutputPort("tilt_command").Eval(context).copy()

    def test_the_port_exists_only_with_the_parameter(self, mpc, cube_mpc):
        names = [mpc.get_input_port(i).get_name() for i in range(mpc.num_input_ports())]
        assert names == ["object_state", "goal", "parameters", "object_heading"]
        assert mpc.GetInputPort("object_heading").size() == 1
        assert not cube_mpc.HasInputPort("object_heading")

    def test_the_measured_heading_is_the_one_planned_with(self, mpc):
        params = mpc.model.nominal_parameters()
        turned = params.copy()
        turned[mpc.model.parameter_index("heading")] = 0.4
        plan = mpc.solve(np.zeros(8), [0.06, 0.08], turned, np.zeros(2)).U
        expected = plan[0]
        # The port's heading wins over the parameters' (0 here), exactly.
        np.testing.assert_array_equal(self._first_command(mpc, 0.4, params), expected)
        np.testing.assert_array_equal(self._first_command(mpc, None, turned), expected)
        # Unconnected, or not finite: the parameters' heading.
        level_plan = mpc.solve(np.zeros(8), [0.06, 0.08], params, np.zeros(2)).U
        level = level_plan[0]
        np.testing.assert_array_equal(self._first_command(mpc, math.nan, params), level)
        np.testing.assert_array_equal(self._first_command(mpc), level)
        assert not np.array_equal(expected, level)
        # Turned by 0.4 rad, the drive towards the goal needs another roll / pitch mix.
        assert np.max(np.abs(plan - level_plan)) > 0.02
