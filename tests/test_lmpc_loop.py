"""LMPC with the shipped policy (assets/policies/lmpc_policy.pt) in the closed loop."""


import numpy as np
import pytest
from replicas import check_bound, check_each, ess, run_replicas

from dart_drake.episode import run_episode
from dart_drake.scenario import LoadScenario
from dart_drake.systems.policy import default_policy_path, load_policy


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


@pytest.mark.parametrize("preset, folder", [
    ("default", ""), ("unknown_friction", ""), ("lmpc_v10", ""), ("lmpc_v1", "lmpc_v1/"),
    ("unknown_friction_lmpc_v1", "lmpc_v1/"), ("lmpc_v4", "lmpc_v4/"),
    ("unknown_friction_lmpc_v4", "lmpc_v4/"), ("lmpc_v9", "lmpc_v9/"),
    ("unknown_friction_lmpc_v9", "lmpc_v9/")])
def test_each_preset_loads_its_own_policy(preset, folder):
    """The closed loop of a preset runs the policy its ppo_adapter.policy names: the file
    under assets/policies/ trained for that preset's adapter settings."""
    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.controllers import policy_file
    from dart_drake.parser import assets_dir
    s = LoadScenario(preset)
    expected = assets_dir() / "policies" / folder / "lmpc_policy.pt"
    assert s.ppo_adapter.policy == f"package://dart_drake/policies/{folder}lmpc_policy.pt"
    assert policy_file(s) == expected
    s.station = "gimbal"
    running = MakeClosedLoop(s, "lmpc").parameter_source.policy
    assert running.path == expected
    assert running.metadata == load_policy(expected).metadata


def test_dual_arm_lmpc_brings_the_cube_to_the_goal():
    runs = run_replicas(_scenario("dual_arm", 6.0), "lmpc")
    check_bound(runs, ess, 5e-3, "e_ss")
    config = LoadScenario("default").ppo_adapter
    assert config.identifier and config.step_bound == 0.5 and config.leak == 0.0

    def adapted_within_bounds(run):
        # The adapter ran and psi stayed strictly inside its bounds.
        psi = run.log.parameters
        assert psi.shape[1] == 10 and np.all(np.isfinite(psi))
        upper = np.array([2.0, 2.0, 1.0, 1.0, 3.0, 0.5, 20.0, 20.0, 0.5, 1.0])
        assert np.all(psi >= 0.0) and np.all(psi < upper)
        # The model starts from the cube's own friction (0.1) here, and the policy, which
        # observes the identifier, keeps the adapted friction within 25 % of it; the other
        # entries never move.
        assert np.all(np.abs(psi[-1, 2:4] / 0.1 - 1.0) <= 0.25), psi[-1, 2:4]
        np.testing.assert_array_equal(
            np.delete(psi, [2, 3], axis=1),
            np.delete(np.repeat(psi[:1], len(psi), 0), [2, 3], axis=1))

    check_each(runs, adapted_within_bounds)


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


@pytest.mark.parametrize("version,names,obs_dim,refusal,moved", [
    ("lmpc_v1", ("drive_scale_x", "drive_scale_y", "mu_x", "mu_y"), 50,
     r"prediction_error false \(adapter true\), .*adapted .*step_bound 0.1 \(adapter 0.5\)",
     [0, 1, 2, 3]),
    ("lmpc_v4", ("mu_x", "mu_y"), 58,
     r"identifier null \(adapter true\).*step_bound 0.1 \(adapter 0.5\)", [2, 3]),
    ("lmpc_v9", ("mu_x", "mu_y"), 58, r"step_bound 0.1 \(adapter 0.5\), .*leak 0.1 "
     r"\(adapter 0.0\)", [2, 3]),
])
def test_the_earlier_policies_fit_their_presets_and_run(version, names, obs_dim, refusal,
                                                        moved):
    """assets/policies/lmpc_v1/, lmpc_v4/ and lmpc_v9/ load into the adapters of their
    presets, and not into the default adapter (none observes the identifier; v1:
    observation layout v1, other entries adapted; all: step bound 0.1; v9: a leak); the
    preset's adapter block names its own policy, so an episode with it runs that
    policy."""
    from dart_drake.controllers import MakeMpcModel
    from dart_drake.systems.policy import PolicyError
    from dart_drake.systems.ppo_adapter import PpoParameterAdapter
    path = default_policy_path().parent / version / "lmpc_policy.pt"
    policy = load_policy(path)
    assert policy.parameter_names == names and policy.obs_dim == obs_dim
    assert (path.parent / "MODEL_CARD.md").exists()
    for name in (version, f"unknown_friction_{version}"):
        s = LoadScenario(name)
        PpoParameterAdapter(MakeMpcModel(s, "lmpc"), s.ppo_adapter, policy)
    default = LoadScenario("default")
    with pytest.raises(PolicyError, match=refusal):
        PpoParameterAdapter(MakeMpcModel(default, "lmpc"), default.ppo_adapter, policy)
    s = _scenario("gimbal", 1.0)
    s.ppo_adapter = LoadScenario(version).ppo_adapter
    s.learned_model = LoadScenario(version).learned_model
    log = run_episode(s, "lmpc")
    assert log.status == "ok"
    assert LoadScenario(data=log.scenario_yaml).ppo_adapter.policy == (
        f"package://dart_drake/policies/{version}/lmpc_policy.pt")
    # Only the adapted entries moved.
    changed = np.any(log.parameters != log.parameters[0], axis=0)
    assert list(np.nonzero(changed)[0]) == moved
