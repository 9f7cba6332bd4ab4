"""Runtime faults, disturbances, determinism and long runs of the closed loop."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus
from replicas import check_bound, check_each, ess, final_error, run_replicas

from dart_drake.closed_loop import MakeClosedLoop
from dart_drake.episode import EpisodeLog, EpisodeMonitor, episode_summary, run_episode
from dart_drake.metrics import settling_time
from dart_drake.scenario import LoadScenario
from dart_drake.systems import impedance_qp as qp
from dart_drake.systems.faults import FaultInjectingTrayTiltMpc, MpcFaultConfig
from dart_drake.systems.goal_schedule import GoalSchedule, goal_at
from dart_drake.systems.mpc import STATUS_FALLBACK, STATUS_OK, STATUS_SAFE
from dart_drake.systems.object_push import ObjectPush, ObjectPushConfig


def _scenario(station="gimbal", duration=4.0, **changes):
    s = LoadScenario("default")
    s.station = station
    s.duration = duration
    for name, value in changes.items():
        setattr(s, name, value)
    return s


def _updates(log):
    """Rows of the MPC status log at which an update happened (one per update)."""
    n = log.mpc_status[:, 4]
    return np.nonzero(np.r_[n[0] > 0, np.diff(n) > 0])[0]


# --------------------------------------------------------------------------- fault injection
def test_fault_pattern_is_a_function_of_seed_and_update_index():
    config = MpcFaultConfig(failure_fraction=0.2, seed=3, start_time=1.0, end_time=9.0)
    pattern = [config.fails(k, 5.0) for k in range(2000)]
    assert pattern == [config.fails(k, 5.0) for k in range(2000)]
    assert 0.17 < np.mean(pattern) < 0.23
    other = dc.replace(config, seed=4)
    assert pattern != [other.fails(k, 5.0) for k in range(2000)]
    assert not any(config.fails(k, t) for k in range(200) for t in (0.99, 9.0))
    assert all(MpcFaultConfig(failure_fraction=1.0).fails(k, 0.0) for k in range(50))
    assert not any(MpcFaultConfig().fails(k, 0.0) for k in range(50))


def test_closed_loop_uses_the_faulty_mpc_only_when_asked():
    assert type(MakeClosedLoop(_scenario()).mpc).__name__ == "TrayTiltMpc"
    faulty = _scenario(faults=MpcFaultConfig(failure_fraction=0.2))
    assert isinstance(MakeClosedLoop(faulty).mpc, FaultInjectingTrayTiltMpc)


def test_cube_reaches_the_goal_with_20_percent_of_solves_failing():
    s = _scenario(faults=MpcFaultConfig(failure_fraction=0.2, mode="error", seed=1))
    s.object.mass, s.object.friction, s.goal = 1.0, 0.1, [0.1, 0.0]
    runs = run_replicas(s)
    check_bound(runs, final_error, 0.01, "final error")
    check_bound(runs, ess, 0.01, "e_ss")

    def faults_show(run):
        log, summary = run.log, run.summary
        codes = log.mpc_status[_updates(log), 0]
        injected = [s.faults.fails(k, 0.0) for k in range(len(codes))]
        # Every injected failure shows on the status port (a real one may add to them).
        assert np.all(codes[np.array(injected)] != STATUS_OK)
        assert 0.1 * len(codes) <= summary["mpc_fallbacks"] <= 0.35 * len(codes)
        assert summary["mpc_fallbacks"] == int(np.sum(codes == STATUS_FALLBACK))
        assert summary["mpc_failures"] == summary["mpc_fallbacks"] + summary["mpc_safe_holds"]

    check_each(runs, faults_show)


@pytest.mark.parametrize("mode", ["error", "timeout"])
def test_all_solves_failing_ends_in_the_level_tray(mode):
    s = _scenario(duration=1.2, faults=MpcFaultConfig(failure_fraction=1.0, mode=mode,
                                                      start_time=0.5))
    # No real solve may fail before the injected ones (none does unless the wall-clock
    # limit cuts one short on a loaded machine).
    s.mpc = dc.replace(s.mpc, max_consecutive_failures=3, ipopt_max_cpu_time=60.0,
                       ipopt_max_cpu_time_cold=60.0)
    log = run_episode(s)
    rows = _updates(log)
    t, codes, u = log.t[rows], log.mpc_status[rows, 0], log.u[rows]
    consecutive = log.mpc_status[rows, 2]
    before, after = t < 0.5 - 1e-9, t >= 0.5 - 1e-9
    assert np.all(codes[before] == STATUS_OK)
    # Failures 1 and 2: the shifted previous plan (a tilted tray here); from the 3rd on:
    # the level tray, exactly.
    np.testing.assert_array_equal(consecutive[after], np.arange(1, after.sum() + 1))
    np.testing.assert_array_equal(codes[after][:2], [STATUS_FALLBACK] * 2)
    assert np.all(codes[after][2:] == STATUS_SAFE)
    assert np.abs(u[after][:2]).max() > 1e-3
    assert np.all(u[after][2:] == 0.0)
    assert np.all(log.u[rows[after][2]:] == 0.0)  # And held between updates.
    summary = episode_summary(log)
    assert summary["mpc_fallbacks"] == 2 and summary["mpc_safe_holds"] == after.sum() - 2
    assert log.status == "ok"


def test_failed_qp_holds_gravity_and_recovers(monkeypatch):
    from dart_drake.scenario import Scenario
    from dart_drake.station import (
        X_TG,
        MakeControllerPlant,
        SolveInitialArmPositions,
        X_WT_nominal,
    )
    from dart_drake.systems.impedance_qp import DualArmImpedanceQp
    scenario = Scenario()
    plant, q0 = MakeControllerPlant(scenario), SolveInitialArmPositions(scenario)
    dut = DualArmImpedanceQp(
        plant, scenario.impedance_qp, X_WT_nominal=X_WT_nominal(scenario),
        X_TG_left=X_TG(scenario, "left"), X_TG_right=X_TG(scenario, "right"),
        q_nominal=q0, shaper_config=scenario.tilt_shaper)
    context = dut.CreateDefaultContext()
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q0 + 0.02)
    gravity = -plant.CalcGravityGeneralizedForces(plant_context)

    def step(x, u):
        dut.GetInputPort("arms_state").FixValue(context, x)
        dut.GetInputPort("tilt_command").FixValue(context, np.asarray(u, dtype=float))
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        return (np.array(dut.GetOutputPort("joint_torques").Eval(context)),
                np.array(dut.GetOutputPort("status").Eval(context)))

    x = np.concatenate([q0 + 0.02, np.zeros(14)])
    tau, status = step(x, [0.1, 0.0])
    assert status[0] == 0 and np.abs(tau - gravity).max() > 0.1
    # Contradictory acceleration bounds: OSQP and the Clarabel fallback both report an
    # infeasible problem.
    box = dut._kinematic_box
    monkeypatch.setattr(dut, "_kinematic_box",
                        lambda *args: (np.ones(14), -np.ones(14)))
    tau, status = step(x, [0.1, 0.0])
    np.testing.assert_allclose(tau, gravity, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(status[[0, 2, 3]], [qp.STATUS_SAFE, 1, 2])
    monkeypatch.setattr(dut, "_kinematic_box", box)
    tau, status = step(x, [0.1, 0.0])
    np.testing.assert_array_equal(status[[0, 2, 3]], [qp.STATUS_OK, 1, 3])
    assert np.abs(tau - gravity).max() > 0.1


# --------------------------------------------------------------------------- the monitor
def _monitored(scenario):
    loop = MakeClosedLoop(scenario)
    simulator = Simulator(loop.diagram)
    root = simulator.get_mutable_context()
    simulator.Initialize()
    return loop, root, EpisodeMonitor(loop, root)


def _move_object(loop, root, X_WO):
    plant = loop.station_info.plant
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(root),
                          loop.station_info.object_body, X_WO)
    estimator_context = loop.estimator.GetMyMutableContextFromRoot(root)
    estimator_context.SetDiscreteState(
        loop.estimator.EvalUniquePeriodicDiscreteUpdate(estimator_context).value())


def test_monitor_ends_the_episode_on_lift_off_and_on_non_finite_state():
    s = _scenario(duration=1.0)
    loop, root, monitor = _monitored(s)
    rest = 0.35 + 0.005 + 0.025
    _move_object(loop, root, RigidTransform([0.05, 0.0, rest + 0.009]))
    assert monitor(root).severity() == EventStatus.Severity.kSucceeded
    _move_object(loop, root, RigidTransform([0.05, 0.0, rest + 0.011]))
    assert monitor(root).severity() == EventStatus.Severity.kReachedTermination
    assert monitor.status == "dropped" and "lost contact" in monitor.reason
    assert "+11.0 mm" in monitor.reason

    loop, root, monitor = _monitored(s)
    _move_object(loop, root, RigidTransform([np.nan, 0.0, rest]))
    assert monitor(root).severity() == EventStatus.Severity.kReachedTermination
    assert monitor.status == "failed" and "non-finite" in monitor.reason


def test_an_upward_push_lifts_the_object_off_and_the_episode_ends_dropped():
    push = ObjectPushConfig(time=0.3, impulse=[0.0, 0.0, 1.5])  # 1.5 m/s up for 1 kg
    log = run_episode(_scenario(duration=1.0, push=push))
    assert log.status == "dropped" and "lost contact" in log.reason, log.reason
    assert 0.3 < log.sim_time_s < 0.4
    summary = episode_summary(log)
    assert summary["status"] == "dropped"


def test_a_sideways_push_throws_the_object_off_the_tray():
    push = ObjectPushConfig(time=0.2, impulse=[0.0, 3.0, 0.0])  # 3 m/s along tray y
    log = run_episode(_scenario(duration=1.5, push=push))
    assert log.status == "dropped" and "left the tray" in log.reason, log.reason


def test_push_delivers_its_impulse_in_whole_plant_steps():
    dt = 0.002
    config = ObjectPushConfig(time=0.5, impulse=[0.2, -0.1, 0.05], duration=0.01)
    dut = ObjectPush(config, body_index=3, time_step=dt)
    context = dut.CreateDefaultContext()
    X_WT = RigidTransform(RollPitchYaw(0.2, -0.1, 0.0), [0.0, 0.0, 0.35])
    dut.GetInputPort("tray_pose").FixValue(context, X_WT)
    total = np.zeros(3)
    steps = 0
    for k in range(400):
        context.SetTime(k * dt * (1 + 1e-15))  # Imperfect step times.
        forces = dut.GetOutputPort("applied_spatial_force").Eval(context)
        for f in forces:
            assert int(f.body_index) == 3
            np.testing.assert_array_equal(f.F_Bq_W.rotational(), np.zeros(3))
            total += f.F_Bq_W.translational() * dt
            steps += 1
    assert steps == 5
    np.testing.assert_allclose(X_WT.rotation().inverse() @ total, config.impulse, atol=1e-12)


# --------------------------------------------------------------------------- goal sequence
def test_goal_schedule_holds_each_goal_from_its_time():
    goals = [[1.0, 0.1, 0.0], [2.5, 0.0, -0.05]]
    dut = GoalSchedule([0.05, 0.05], goals)
    context = dut.CreateDefaultContext()
    for t, expected in ((0.0, [0.05, 0.05]), (0.999, [0.05, 0.05]), (1.0, [0.1, 0.0]),
                        (2.4, [0.1, 0.0]), (2.5, [0.0, -0.05]), (100.0, [0.0, -0.05])):
        context.SetTime(t)
        np.testing.assert_array_equal(dut.GetOutputPort("goal").Eval(context), expected)
        np.testing.assert_array_equal(goal_at([0.05, 0.05], goals, t), expected)
    with pytest.raises(ValueError, match="increase"):
        GoalSchedule([0, 0], [[1.0, 0, 0], [1.0, 0.1, 0]])


def test_mpc_adapter_and_reward_see_the_same_goal_source():
    from dart_drake.rl.env import reward_wiring
    from dart_drake.systems.reward import RewardConfig
    s = _scenario(goals=[[0.5, 0.0, 0.05]])
    loop = MakeClosedLoop(s, "lmpc", external_action=True,
                          prebuild_callback=reward_wiring(RewardConfig(), 0.016, s))
    goal = loop.diagram.GetSubsystemByName("goal")
    assert isinstance(goal, GoalSchedule)
    for name in ("mpc", "ppo_adapter", "reward"):
        system = loop.diagram.GetSubsystemByName(name)
        connected = loop.diagram.connection_map()[(system, system.GetInputPort("goal")
                                                   .get_index())]
        assert connected == (goal, goal.GetOutputPort("goal").get_index()), name


def test_episode_log_keeps_the_goal_at_each_sample_and_loads_old_files(tmp_path):
    s = _scenario(duration=0.6, goals=[[0.3, 0.0, 0.05]])
    log = run_episode(s)
    switch = np.searchsorted(log.t, 0.3 - 1e-9)
    np.testing.assert_array_equal(log.goals[:switch], [[0.1, 0.0]] * switch)
    np.testing.assert_array_equal(log.goals[switch:], [[0.0, 0.05]] * (len(log.t) - switch))
    np.testing.assert_array_equal(log.goal, [0.0, 0.05])
    summary = episode_summary(log)
    assert [g["goal"] for g in summary["goal_segments"]] == [[0.1, 0.0], [0.0, 0.05]]
    # A file written before goals/true_object_state/qp_status/weld_gap existed.
    old = {k: getattr(log, k) for k in ("t", "object_state", "goal", "u", "tilt", "tau",
                                        "mpc_status", "parameters")}
    import json
    meta = {k: getattr(log, k) for k in ("status", "reason", "method", "station",
                                         "wall_time_s", "scenario_yaml")}
    np.savez_compressed(tmp_path / "old.npz", meta=np.array(json.dumps(meta)), **old)
    again = EpisodeLog.load(tmp_path / "old.npz")
    assert again.goals.size == 0 and again.weld_gap.size == 0
    np.testing.assert_array_equal(again.goal_per_sample, np.tile(log.goal, (len(log.t), 1)))


# --------------------------------------------------------------------------- determinism
def _noisy(seed):
    s = _scenario(duration=1.0, seed=seed)
    s.estimator.position_noise = 0.001
    # Wall-clock limits are the one source of run-to-run differences: lift them so that no
    # solve is cut short by the load on the machine.
    s.mpc = dc.replace(s.mpc, ipopt_max_cpu_time=60.0, ipopt_max_cpu_time_cold=60.0)
    return s


def test_same_scenario_and_seed_give_the_same_episode_log():
    first, second, other = (run_episode(_noisy(seed)) for seed in (7, 7, 8))
    a, b, c = (log.reproducible_arrays() for log in (first, second, other))
    assert a["true_object_state"].shape == a["object_state"].shape  # Noise is on.
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for name in ("status", "reason", "method", "station", "scenario_yaml"):
        assert getattr(first, name) == getattr(second, name)
    # The seed matters: the noise, hence the measured state and the commands, differ.
    assert not np.array_equal(a["object_state"], c["object_state"])
    assert not np.array_equal(a["u"], c["u"])


# --------------------------------------------------------------------------- dual arm
def test_dual_arm_logs_the_weld_gap_and_qp_status():
    runs = run_replicas(_scenario("dual_arm", duration=1.0))

    def logged(run):
        log, summary = run.log, run.summary
        assert log.status == "ok", log.reason
        assert log.weld_gap.shape == (len(log.t), 2) and log.qp_status.shape == (len(log.t), 4)
        assert summary["weld_gap_max_m"] > 0
        assert summary["qp_failures"] == 0 and summary["qp_rejected_commands"] == 0

    check_bound(runs, lambda r: r.summary["weld_gap_max_m"], 1e-3, "largest weld gap",
                strict=True)
    check_each(runs, logged)


# --------------------------------------------------------------------------- long run
LONG_RUN_GOALS = [[0.0, 0.1, 0.0], [25.0, -0.08, 0.05], [45.0, 0.05, -0.08],
                  [70.0, -0.1, -0.05], [95.0, 0.0, 0.0]]


@pytest.mark.slow
def test_gimbal_120_s_with_changing_goals_stays_bounded_and_reaches_each_goal():
    s = _scenario(duration=120.0, goal=[0.1, 0.0], goals=LONG_RUN_GOALS)
    runs = run_replicas(s)

    def bounded(run):
        log = run.log
        assert log.status == "ok", log.reason
        assert log.sim_time_s == pytest.approx(120.0)
        for name, value in log.reproducible_arrays().items():
            assert np.all(np.isfinite(value)), name
        assert np.all(np.abs(log.u) <= s.mpc.u_max + 1e-12)
        assert np.all(np.abs(log.tilt) <= s.tilt_shaper.max_tilt + 0.05)
        segments = run.summary["goal_segments"]
        assert [g["goal"] for g in segments] == [row[1:] for row in LONG_RUN_GOALS]

    # Each goal is reached: within 1 cm for good, less than 10 s after it was set.
    ends = [row[0] for row in LONG_RUN_GOALS[1:]] + [120.0 + 1.0]

    def per_goal(run):
        """(settling time into 1 cm, final error) of each goal; inf if the episode ended
        early."""
        log, out = run.log, []
        if log.status != "ok":
            return [(np.inf, np.inf)]
        for g, end in zip(run.summary["goal_segments"], ends, strict=True):
            inside = (log.t >= g["t_start"]) & (log.t < end)
            err = np.linalg.norm(log.p_TO_true[inside] - g["goal"], axis=1)
            out.append((settling_time(log.t[inside], err, 0.01), g["final_error_m"]))
        return out

    check_bound(runs, lambda r: max(ts for ts, _ in per_goal(r)), 10.0,
                "longest settling time into 1 cm", scale=1.0, unit="s")
    check_bound(runs, lambda r: max(e for _, e in per_goal(r)), 0.01, "largest final error")
    check_each(runs, bounded)
