"""`dart-drake train --backend ray`: the Ray vector env steps as SB3's subprocess one
does."""

import numpy as np
import pytest

pytest.importorskip("ray", reason="the Ray backend needs `pip install 'ray==2.61.*'`")
pytest.importorskip("stable_baselines3")


def _rollout(vec, steps: int, seed: int) -> dict:
    """Seeds and resets `vec`, then steps it with random actions; everything it returned."""
    vec.seed(seed)
    out = {"reset": vec.reset(), "reset_infos": [list(vec.reset_infos)], "steps": []}
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (vec.num_envs, *vec.action_space.shape))
        out["steps"].append(vec.step(actions))
        out["reset_infos"].append(list(vec.reset_infos))
    return out


def _comparable(info: dict) -> dict:
    """An info dict without its wall-clock entry (Monitor's episode time "t")."""
    info = dict(info)
    if "episode" in info:
        info["episode"] = {k: v for k, v in info["episode"].items() if k != "t"}
    return info


def test_ray_vec_env_gives_the_subprocess_envs_rollouts():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from dart_drake.ray_cluster import ray_session
    from dart_drake.rl.env import TrainingEnvConfig
    from dart_drake.rl.ray_vec_env import RayVecEnv
    from dart_drake.rl.train import _make_env_fn
    from dart_drake.scenario import DumpScenario, LoadScenario
    # 6 steps an episode: the rollout crosses two episode ends in each env.
    env_config = TrainingEnvConfig(episode_seconds=0.3)
    steps, seed = 14, 5

    def probe(vec) -> dict:
        vec.set_attr("probe_value", 7, indices=[1])
        return {"wrapped": vec.env_is_wrapped(Monitor),
                "rewards": vec.env_method("get_episode_rewards"),
                "lengths": vec.env_method("get_episode_lengths", indices=1),
                "render_mode": vec.get_attr("render_mode"),
                "probe_value": vec.get_attr("probe_value", indices=1),
                "has_probe": vec.has_attr("probe_value")}

    local = SubprocVecEnv([_make_env_fn(i, 3, env_config, "default") for i in range(2)],
                          start_method="spawn")
    try:
        expected, expected_probe = _rollout(local, steps, seed), probe(local)
    finally:
        local.close()
    # The Ray workers get the scenario as text, as on a cluster without shared files.
    text = DumpScenario(LoadScenario("default"))
    with ray_session("", 2):
        vec = RayVecEnv([_make_env_fn(i, 3, env_config, scenario_yaml=text)
                         for i in range(2)])
        try:
            got, got_probe = _rollout(vec, steps, seed), probe(vec)
            with pytest.raises(AttributeError):
                vec.get_attr("probe_value", indices=0)
        finally:
            vec.close()

    np.testing.assert_array_equal(got["reset"], expected["reset"])
    assert got["reset_infos"] == expected["reset_infos"]
    ends = 0
    for (obs, rewards, dones, infos), (obs0, rewards0, dones0, infos0) in zip(
            got["steps"], expected["steps"], strict=True):
        np.testing.assert_array_equal(obs, obs0)
        np.testing.assert_array_equal(rewards, rewards0)
        np.testing.assert_array_equal(dones, dones0)
        assert rewards.dtype == rewards0.dtype and dones.dtype == dones0.dtype == bool
        for info, info0 in zip(infos, infos0, strict=True):
            terminal = info.pop("terminal_observation", None)
            terminal0 = info0.pop("terminal_observation", None)
            np.testing.assert_array_equal(terminal, terminal0)
            assert _comparable(info) == _comparable(info0)
            ends += terminal is not None
    assert ends == 2 * 2  # Each env's episodes ended after steps 6 and 12 (time limit).
    assert got["steps"][5][3][0]["TimeLimit.truncated"] is True
    assert got_probe == expected_probe
    assert got_probe["wrapped"] == [True, True] and got_probe["probe_value"] == [7]
    assert got_probe["lengths"] == [[6, 6]] and not got_probe["has_probe"]

