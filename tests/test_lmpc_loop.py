"""LMPC with the shipped policy (assets/policies/lmpc_policy.pt) in the closed loop."""


import numpy as np

from dart_drake.closed_loop import episode_summary, run_episode
from dart_drake.rl.policy import default_policy_path, load_policy
from dart_drake.scenario import LoadScenario


def _scenario(station, duration, **changes):
    s = LoadScenario("default")
    s.station = station
    s.duration = duration
    s.goal = [0.1, 0.0]
    for name, value in changes.items():
        setattr(s, name, value)
    return s


def test_the_shipped_policy_loads_and_fits_the_default_adapter():
    policy = load_policy()
    assert default_policy_path().exists()
    assert policy.parameter_names == tuple(LoadScenario("default").ppo_adapter.adapted)
    card = default_policy_path().parent / "MODEL_CARD.md"
    assert card.exists() and "dart-drake train" in card.read_text()


def test_dual_arm_lmpc_brings_the_cube_to_the_goal():
    log = run_episode(_scenario("dual_arm", 6.0), "lmpc")
    summary = episode_summary(log)
    assert log.status == "ok", log.reason
    assert summary["steady_state_error_m"] <= 5e-3, summary
    # The adapter ran and psi stayed strictly inside its bounds.
    psi = log.parameters
    assert psi.shape[1] == 10 and np.all(np.isfinite(psi))
    upper = np.array([2.0, 2.0, 1.0, 1.0, 3.0, 0.5, 20.0, 20.0, 0.5, 1.0])
    assert np.all(psi >= 0.0) and np.all(psi < upper)


def test_lmpc_is_deterministic_with_a_fixed_seed():
    def noisy(seed):
        s = _scenario("gimbal", 1.5, seed=seed)
        s.estimator.position_noise = 0.001
        return s

    first, second, other = (run_episode(noisy(seed), "lmpc").reproducible_arrays()
                            for seed in (3, 3, 4))
    for name in first:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)
    assert not np.array_equal(first["object_state"], other["object_state"])
    # psi moved, so the policy is part of what was reproduced.
    assert not np.allclose(first["parameters"][0], first["parameters"][-1])


def test_the_alternative_v4_policy_fits_its_preset_and_runs():
    """assets/policies/lmpc_v4/ (prediction-error observation, friction entries adapted)
    loads into the adapter of its preset, and not into the default adapter."""
    import pytest

    from dart_drake.rl.policy import PolicyError
    from dart_drake.systems.ppo_adapter import PpoParameterAdapter
    path = default_policy_path().parent / "lmpc_v4" / "lmpc_policy.pt"
    policy = load_policy(path)
    assert policy.parameter_names == ("mu_x", "mu_y") and policy.obs_dim == 58
    assert (path.parent / "MODEL_CARD.md").exists()
    from dart_drake.closed_loop import MakeMpcModel
    for name in ("lmpc_v4", "unknown_friction_lmpc_v4"):
        s = LoadScenario(name)
        PpoParameterAdapter(MakeMpcModel(s, "lmpc"), s.ppo_adapter, policy)
    default = LoadScenario("default")
    with pytest.raises(PolicyError, match="obs_dim 58"):
        PpoParameterAdapter(MakeMpcModel(default, "lmpc"), default.ppo_adapter, policy)
    s = _scenario("gimbal", 1.0)
    s.ppo_adapter = LoadScenario("lmpc_v4").ppo_adapter
    log = run_episode(s, "lmpc", policy=path)
    assert log.status == "ok"
    # Only the two friction entries moved.
    moved = np.any(log.parameters != log.parameters[0], axis=0)
    assert list(np.nonzero(moved)[0]) == [2, 3]
