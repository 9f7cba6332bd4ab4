"""`dart-drake train --backend ray`: the Ray vector env steps as SB3's subprocess one does,
a smoke run on a local Ray, and one error line (exit status 2) for a bad backend or
address."""

import json
import socket

import numpy as np
import pytest

pytest.importorskip("ray", reason="the Ray backend needs `pip install 'ray==2.61.*'`")
pytest.importorskip("stable_baselines3")

from dart_drake.cli import main  # noqa: E402
from dart_drake.scenario import ConfigError  # noqa: E402


def _error_line(capsys, argv) -> str:
    """Runs the CLI; asserts exit status 2 and one stderr line; returns it."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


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


#: The two sides run in different processes (Ray's workers with one OpenMP thread): one CI
#: run saw an observation differ by 1.4e-14, which 5 runs under load did not reproduce. A
#: wrong env, order, seed or reset differs by far more than this.
RTOL, ATOL = 1e-9, 1e-12


def _assert_close(got, expected, where: str = "") -> None:
    """Equal structure and types, numbers to RTOL/ATOL (bools and ints exactly)."""
    if isinstance(expected, dict):
        assert isinstance(got, dict) and got.keys() == expected.keys(), where
        for key in expected:
            _assert_close(got[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, (list, tuple)):
        assert type(got) is type(expected) and len(got) == len(expected), where
        for i, (a, b) in enumerate(zip(got, expected)):
            _assert_close(a, b, f"{where}[{i}]")
    elif isinstance(expected, (bool, int, str, np.bool_)) or expected is None:
        assert got == expected and type(got) is type(expected), where
    else:
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL, err_msg=where)


@pytest.mark.slow  # 25-50 s of the default run; CI runs it with the slow tests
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

    # The tolerance tells the envs apart: theirs differ by far more.
    assert np.abs(expected["reset"][0] - expected["reset"][1]).max() > 1e3 * ATOL
    assert min(np.abs(o[0] - o[1]).max() for o, *_ in expected["steps"]) > 1e3 * ATOL
    np.testing.assert_allclose(got["reset"], expected["reset"], rtol=RTOL, atol=ATOL)
    _assert_close(got["reset_infos"], expected["reset_infos"], "reset_infos")
    ends = 0
    for k, ((obs, rewards, dones, infos), (obs0, rewards0, dones0, infos0)) in enumerate(zip(
            got["steps"], expected["steps"], strict=True)):
        np.testing.assert_allclose(obs, obs0, rtol=RTOL, atol=ATOL, err_msg=f"step {k}")
        np.testing.assert_allclose(rewards, rewards0, rtol=RTOL, atol=ATOL,
                                   err_msg=f"step {k}")
        np.testing.assert_array_equal(dones, dones0)
        assert obs.dtype == obs0.dtype and obs.shape == obs0.shape
        assert rewards.dtype == rewards0.dtype and dones.dtype == dones0.dtype == bool
        for info, info0 in zip(infos, infos0, strict=True):
            terminal = info.pop("terminal_observation", None)
            terminal0 = info0.pop("terminal_observation", None)
            assert (terminal is None) == (terminal0 is None)
            if terminal is not None:
                np.testing.assert_allclose(terminal, terminal0, rtol=RTOL, atol=ATOL)
            _assert_close(_comparable(info), _comparable(info0), f"step {k} info")
            ends += terminal is not None
    assert ends == 2 * 2  # Each env's episodes ended after steps 6 and 12 (time limit).
    assert got["steps"][5][3][0]["TimeLimit.truncated"] is True
    assert got_probe == expected_probe
    assert got_probe["wrapped"] == [True, True] and got_probe["probe_value"] == [7]
    assert got_probe["lengths"] == [[6, 6]] and not got_probe["has_probe"]


@pytest.mark.slow
def test_smoke_training_on_a_local_ray_writes_the_policy_and_records_the_backend(tmp_path):
    from dart_drake.systems.policy import load_policy
    argv = ["train", "--smoke", "--backend", "ray", "--workers", "2", "--out", str(tmp_path)]
    assert main(argv) == 0
    policy = load_policy(tmp_path / "policy.pt")
    train_json = json.loads((tmp_path / "train.json").read_text())
    recipe = policy.provenance
    assert train_json["recipe"] == recipe
    assert recipe["command"] == ["dart-drake", *argv]
    assert (recipe["backend"], recipe["ray_address"], recipe["workers"]) == ("ray", "", 2)
    assert train_json["config"]["backend"] == "ray"
    assert recipe["versions"]["ray"] not in ("", None, "unknown")
    assert recipe["timesteps_done"] >= 256
    assert policy.obs_dim > 0 and policy.act_dim > 0
    assert list((tmp_path / "checkpoints").glob("ppo_*_steps.zip"))


def test_a_bad_backend_or_ray_address_is_one_line_with_exit_2(capsys, tmp_path):
    out = ["--out", str(tmp_path)]
    line = _error_line(capsys, ["train", "--backend", "slurm", *out])
    assert "argument --backend: invalid choice: 'slurm'" in line
    line = _error_line(capsys, ["train", "--ray-address", "10.0.0.1:6379", *out])
    assert line == "dart-drake: error: --ray-address '10.0.0.1:6379' needs --backend ray"
    with socket.socket() as s:  # A port nobody listens on.
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"127.0.0.1:{port}"
    line = _error_line(capsys, ["train", "--smoke", "--backend", "ray", "--ray-address",
                                address, *out])
    assert line.startswith(f"dart-drake: error: cannot start or join Ray (--ray-address "
                           f"'{address}'): nothing answers at {address} (")
    line = _error_line(capsys, ["train", "--smoke", "--backend", "ray", "--ray-address",
                                "no-port-here", *out])
    assert "cannot start or join Ray (--ray-address 'no-port-here')" in line
    assert not (tmp_path / "policy.pt").exists()
    from dart_drake.rl.train import TrainConfig
    with pytest.raises(ConfigError, match=r"--backend must be one of \('local', 'ray'\)"):
        TrainConfig(backend="slurm").validate()
