"""The LMPC training env, its reward, and the smoke training run."""

import math

import numpy as np
import pytest

from dart_drake.grid import FRICTIONS, MASSES, sample_goal
from dart_drake.rl.env import TrainingEnvConfig, randomized_scenario, reward_wiring
from dart_drake.scenario import Scenario, reachable_half_extents
from dart_drake.systems.reward import RewardConfig, TrayReward


def test_reward_by_hand():
    c = RewardConfig()
    dut = TrayReward(c, 0.016, (0.2, 0.15))
    x = np.zeros(8)
    x[:4] = [0.11, 0.0, 0.01, 0.0]
    r = dut.reward(x, [0.1, 0.0], [0.1, 0.0], [0.05, 0.0])
    e2, v2 = 0.01**2, 0.01**2
    expected = (math.exp(-e2 / (2 * c.sigma_p**2)) * (c.w_p + c.w_v * math.exp(-v2 / (
        2 * c.sigma_v**2))) - c.w_du * 0.05 - c.w_dist * 0.01) * c.scale
    assert r == pytest.approx(expected)
    # At the goal and at rest: the success bonus; off the tray: the penalty.
    at_goal = np.zeros(8)
    at_goal[:2] = [0.1, 0.0]
    assert dut.reward(at_goal, [0.1, 0.0], [0, 0], [0, 0]) == pytest.approx(
        (c.w_p + c.w_v + c.success_bonus) * c.scale)
    off = np.zeros(8)
    off[0] = 0.25
    assert dut.reward(off, [0.1, 0.0], [0, 0], [0, 0]) < -c.off_tray_penalty * c.scale + 1e-9
    assert dut.reward(np.full(8, np.nan), [0.1, 0], [0, 0], [0, 0]) == \
        -c.off_tray_penalty * c.scale


def test_reward_system_holds_the_value_and_the_previous_command():
    dut = TrayReward(RewardConfig(), 0.016, (0.2, 0.15))
    context = dut.CreateDefaultContext()
    x = np.zeros(8)
    dut.GetInputPort("object_state").FixValue(context, x)
    dut.GetInputPort("goal").FixValue(context, [0.1, 0.0])
    dut.GetInputPort("tilt_command").FixValue(context, [0.2, 0.0])
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).value())
    expected = dut.reward(x, [0.1, 0.0], [0.2, 0.0], [0.0, 0.0])
    assert dut.GetOutputPort("reward").Eval(context)[0] == pytest.approx(expected)
    state = context.get_discrete_state_vector().value()
    np.testing.assert_array_equal(state[1:3], [0.2, 0])  # the previous command
    np.testing.assert_array_equal(state[3:], x)  # the previous object state (w_fit)


def test_domain_randomisation_covers_the_grid_and_goals_stay_on_the_tray():
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(400):
        s = randomized_scenario(Scenario(), TrainingEnvConfig(), rng)
        s.validate()
        seen.add((s.object.shape, s.object.mass, s.object.friction))
        r = np.hypot(*s.goal)
        assert 0.08 <= r <= 0.12
        hx, hy = reachable_half_extents(s)
        assert abs(s.goal[0]) <= hx and abs(s.goal[1]) <= hy
    assert len(seen) == 3 * len(MASSES) * len(FRICTIONS) == 18
    a = [sample_goal(np.random.default_rng(5)) for _ in range(2)]
    assert a[0] == a[1]  # reproducible from the seed


def test_env_passes_gymnasium_check_env():
    pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from dart_drake.rl.env import make_training_env
    env = make_training_env(config=TrainingEnvConfig(episode_seconds=0.3))
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape
    obs, reward, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
    assert np.isfinite(reward) and not terminated


def test_smoke_training_writes_a_policy_that_loads(tmp_path):
    pytest.importorskip("stable_baselines3")
    import json

    from dart_drake.cli import main
    from dart_drake.scenario import LoadScenario
    from dart_drake.systems.policy import load_policy
    argv = ["train", "--smoke", "--out", str(tmp_path), "--seed", "3", "--reward-w-fine", "2",
            "--scenario", "lmpc_v4"]
    assert main(argv) == 0
    policy = load_policy(tmp_path / "policy.pt")
    # The policy records its whole recipe, and train.json beside it the same one.
    recipe = policy.provenance
    assert json.loads((tmp_path / "train.json").read_text())["recipe"] == recipe
    assert recipe["command"] == ["dart-drake", *argv]
    assert recipe["seed"] == 3 and recipe["timesteps"] == 256  # the smoke run's step budget
    assert (recipe["backend"], recipe["ray_address"]) == ("local", "")
    assert recipe["timesteps_done"] >= 256
    assert recipe["reward_weights"]["w_fine"] == 2.0 and recipe["reward_weights"]["w_fit"] == 0
    assert recipe["train_config"]["n_steps"] == 128
    adapter = LoadScenario("lmpc_v4").ppo_adapter
    assert recipe["adapter"]["leak"] == adapter.leak == 0.0
    assert recipe["adapter"]["adapted"] == ["mu_x", "mu_y"]
    assert recipe["adapter"]["update_every"] == 25 and "policy" not in recipe["adapter"]
    assert recipe["env"]["episode_seconds"] == 0.8 and recipe["env"]["station"] == "gimbal"
    assert recipe["env"]["nominal_friction"] == 0.1
    assert recipe["scenario"] == "lmpc_v4"
    assert LoadScenario(data=recipe["scenario_yaml"]).ppo_adapter == adapter
    commit = recipe["git_commit"]
    assert commit == "unknown" or (len(commit) == 40 and int(commit, 16) >= 0)
    for name in ("drake", "torch", "stable-baselines3", "numpy", "python"):
        assert recipe["versions"][name] not in ("", None), name
    import stable_baselines3
    import torch
    assert recipe["versions"]["torch"].split("+")[0] == torch.__version__.split("+")[0]
    assert recipe["versions"]["stable-baselines3"] == stable_baselines3.__version__
    from dart_drake.rl.provenance import openblas_core
    assert recipe["machine"]["openblas_core"] == (openblas_core() or "unknown")
    assert set(recipe["machine"]) == {"cpu", "openblas_core", "numpy_simd", "platform"}
    policy = load_policy(tmp_path / "policy.pt")
    # lmpc_v4's adapter moves the 2 friction entries of the 10; the observation holds
    # 4 frames of 12 (layout v2: with the prediction error) and all 10 psi entries.
    assert policy.obs_dim == 58 and policy.act_dim == 2
    assert policy.parameter_names == ("mu_x", "mu_y")
    # It records the update rule it was trained with (lmpc_v4's: without the default's leak).
    assert policy.metadata["info"]["leak"] == 0.0
    assert (tmp_path / "progress.csv").exists()
    assert list((tmp_path / "checkpoints").glob("ppo_*_steps.zip"))


def test_learning_curve_plots_the_rows_with_a_return_and_skips_an_empty_log(tmp_path):
    pytest.importorskip("matplotlib")
    from dart_drake.rl.train import plot_learning_curve
    csv_path = tmp_path / "progress.csv"
    assert plot_learning_curve(csv_path, tmp_path / "missing.png") is None  # No file yet.
    csv_path.write_text("time/total_timesteps,rollout/ep_rew_mean\n64,\n")
    assert plot_learning_curve(csv_path, tmp_path / "empty.png") is None  # No return yet.
    assert not (tmp_path / "empty.png").exists()
    csv_path.write_text("time/total_timesteps,rollout/ep_rew_mean\n64,\n128,1.5\n192,2.5\n")
    png = plot_learning_curve(csv_path, tmp_path / "curve.png")
    assert png == tmp_path / "curve.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_reward_charges_the_logit_distance_of_the_adapted_psi_from_nominal():
    from dart_drake.dynamics.learned import LearnedObjectTrayModel, psi_to_eta
    model = LearnedObjectTrayModel()
    nominal, psi_max = model.nominal_parameters(), model.psi_max
    adapted = [2, 3]  # mu_x, mu_y
    config = RewardConfig(w_psi=0.5)
    dut = TrayReward(config, 0.05, (0.2, 0.15), (nominal, psi_max, adapted))
    plain = TrayReward(RewardConfig(), 0.05, (0.2, 0.15))
    assert not plain.HasInputPort("parameters")
    x, goal, u = np.zeros(8), [0.1, 0.0], [0.0, 0.0]
    psi = nominal.copy()
    psi[2], psi[3], psi[0] = 0.2, 0.05, 1.5  # entry 0 is not adapted: free
    eta = psi_to_eta(psi, psi_max)
    eta0 = psi_to_eta(nominal, psi_max)
    cost = 0.5 * (abs(eta[2] - eta0[2]) + abs(eta[3] - eta0[3])) * config.scale
    base = dut.reward(x, goal, u, u)
    assert base == plain.reward(x, goal, u, u)
    assert dut.reward(x, goal, u, u, psi) == pytest.approx(base - cost, rel=1e-12)
    assert dut.reward(x, goal, u, u, nominal) == pytest.approx(base, abs=1e-15)
    # Through the port, as in the env.
    context = dut.CreateDefaultContext()
    for name, value in (("object_state", x), ("goal", goal), ("tilt_command", u),
                        ("parameters", psi)):
        dut.GetInputPort(name).FixValue(context, value)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).value())
    assert dut.GetOutputPort("reward").Eval(context)[0] == pytest.approx(base - cost)


def test_reward_fine_term_adds_a_5mm_wide_gaussian_only_when_weighted():
    x, goal, u = np.zeros(8), [0.1, 0.0], [0.0, 0.0]
    plain = TrayReward(RewardConfig(), 0.05, (0.2, 0.15))
    config = RewardConfig(w_fine=20.0)
    fine = TrayReward(config, 0.05, (0.2, 0.15))
    for d in (0.0, 0.003, 0.006, 0.05):
        x[0] = 0.1 + d
        extra = 20.0 * math.exp(-d**2 / (2 * 0.005**2)) * config.scale
        assert fine.reward(x, goal, u, u) == pytest.approx(plain.reward(x, goal, u, u) + extra,
                                                           rel=1e-12, abs=1e-15)
    # The point of the term: 3 mm pays clearly more than 6 mm, where the paper's terms
    # (plus our distance shaping) differ by ~6 %.
    x[0] = 0.103
    r3 = fine.reward(x, goal, u, u), plain.reward(x, goal, u, u)
    x[0] = 0.106
    r6 = fine.reward(x, goal, u, u), plain.reward(x, goal, u, u)
    assert r3[1] / r6[1] < 1.07 and r3[0] - r6[0] > 3 * (r3[1] - r6[1])


def test_training_workers_get_the_reward_weights(monkeypatch):
    import dart_drake.rl.env as env_module
    from dart_drake.rl.train import TrainConfig, _make_env_fn, training_env_config
    seen = []

    class _Env:
        def reset(self, seed=None):
            seen.append(seed)

    def fake_make_training_env(base, config):
        seen.append(config)
        return _Env()
    monkeypatch.setattr(env_module, "make_training_env", fake_make_training_env)
    monkeypatch.setattr("stable_baselines3.common.monitor.Monitor", lambda env: env)
    config = TrainConfig(episode_seconds=2.5, reward_w_psi=0.7, reward_w_fine=12.0,
                         reward_w_fit=300.0)
    _make_env_fn(1, 5, training_env_config(config), "default")()
    config, seed = seen
    assert (config.reward.w_psi, config.reward.w_fine, config.reward.w_fit) == (0.7, 12, 300)
    assert config.episode_seconds == 2.5 and seed == 1005


def test_closed_loop_wires_the_adapter_into_the_psi_term():
    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.scenario import LoadScenario
    s = LoadScenario("default")
    s.station = "gimbal"
    loop = MakeClosedLoop(s, "lmpc", external_action=True,
                          prebuild_callback=reward_wiring(RewardConfig(w_psi=0.5), 0.05, s))
    reward = loop.diagram.GetSubsystemByName("reward")
    assert reward.HasInputPort("parameters")
    loop0 = MakeClosedLoop(s, "lmpc", external_action=True,
                          prebuild_callback=reward_wiring(RewardConfig(), 0.05, s))
    assert not loop0.diagram.GetSubsystemByName("reward").HasInputPort("parameters")


def test_reward_fit_term_charges_the_adapted_models_one_step_prediction_error():
    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.scenario import LoadScenario
    s = LoadScenario("default")
    s.station = "gimbal"
    config = RewardConfig(w_fit=300.0)
    loop = MakeClosedLoop(s, "lmpc", external_action=True,
                          prebuild_callback=reward_wiring(config, 0.05, s))
    adapter = loop.diagram.GetSubsystemByName("ppo_adapter")
    dut = loop.diagram.GetSubsystemByName("reward")
    assert dut.HasInputPort("parameters")  # wired to the adapter's psi
    model = adapter.model
    nominal = model.nominal_parameters()
    psi = nominal.copy()
    psi[2] = psi[3] = 0.01  # a slippery model...
    x_prev = np.zeros(8)
    x_prev[4], x_prev[5] = 0.05, 0.0  # ...of an object at rest on a tray tilted 0.05 rad
    x = x_prev.copy()  # ...that stays at rest (so the model mispredicts).
    goal, u = [0.1, 0.0], [0.05, 0.0]
    error = adapter.prediction_error(x_prev, x, u, psi)
    assert np.linalg.norm(error) > 0.01  # the slippery model slides
    plain = TrayReward(RewardConfig(), 0.05, (0.2, 0.15))
    base = plain.reward(x, goal, u, u)
    expected = base - 300.0 * np.linalg.norm(error) * config.scale
    assert dut.reward(x, goal, u, u, psi, x_prev) == pytest.approx(expected, rel=1e-12)
    assert dut.reward(x, goal, u, u, psi) == pytest.approx(base)  # no previous state
    assert dut.reward(x, goal, u, u, psi, np.full(8, np.nan)) == pytest.approx(base)
    # Through the ports and the state: the first step has no previous state (term 0), the
    # second charges the error from the state the first one stored.
    context = dut.CreateDefaultContext()
    for name, value in (("object_state", x_prev), ("goal", goal), ("tilt_command", u),
                        ("parameters", psi)):
        dut.GetInputPort(name).FixValue(context, value)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).value())
    assert dut.GetOutputPort("reward").Eval(context)[0] == pytest.approx(
        plain.reward(x_prev, goal, u, [0.0, 0.0]))  # the initial previous command is 0
    dut.GetInputPort("object_state").FixValue(context, x)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context).value())
    assert dut.GetOutputPort("reward").Eval(context)[0] == pytest.approx(expected)
    with pytest.raises(ValueError, match="w_fit"):
        TrayReward(config, 0.05, (0.2, 0.15))  # nothing to predict with


def test_bench_train_reports_both_worker_counts_and_names_the_policy_as_the_scenario_does():
    from dart_drake.rl.train import bench_train
    from dart_drake.scenario import LoadScenario
    result = bench_train("default", steps=3, seconds=0.2)
    assert set(result) == {"env_steps_per_s_1_worker", "env_steps_per_s_2_workers",
                           "speedup_2_workers", "env_step_sim_s",
                           "lmpc_loop_realtime_factor", "lmpc_policy"}
    one, two = result["env_steps_per_s_1_worker"], result["env_steps_per_s_2_workers"]
    assert one > 0 and two > 0 and result["speedup_2_workers"] == two / one
    base = LoadScenario("default")
    assert result["env_step_sim_s"] == (base.ppo_adapter.update_every
                                        * base.plant_config.time_step)
    assert result["lmpc_loop_realtime_factor"] > 0
    # Where the policy is on this machine is not a figure: the scenario's name is.
    assert result["lmpc_policy"] == base.ppo_adapter.policy
    assert result["lmpc_policy"].startswith("package://dart_drake/")


def test_bench_train_times_each_worker_count_it_is_given():
    """`--workers 1,3`: a figure and a speed-up per count, named for the count."""
    from dart_drake.rl.train import bench_train
    result = bench_train("default", steps=2, seconds=0.1, worker_counts=(1, 3))
    assert {"env_steps_per_s_1_worker", "env_steps_per_s_3_workers",
            "speedup_3_workers"} <= set(result)
    assert "env_steps_per_s_2_workers" not in result
    assert result["speedup_3_workers"] == (result["env_steps_per_s_3_workers"]
                                           / result["env_steps_per_s_1_worker"])
