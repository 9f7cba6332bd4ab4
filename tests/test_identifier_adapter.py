"""The LMPC adapter observing the friction identifier (``PpoAdapterConfig.identifier``),
`IdentifierTeacher`, its place in the closed loop and its behaviour clone
(`dart_drake.rl.train.clone_teacher`)."""

import dataclasses
import math

import numpy as np
import pytest

from dart_drake.dynamics.learned import LearnedObjectTrayModel
from dart_drake.dynamics.physics import PhysicsModelConfig
from dart_drake.scenario import ConfigError, LoadScenario
from dart_drake.systems.friction_rls import DIAGNOSTIC_NAMES
from dart_drake.systems.ppo_adapter import (
    IDENTIFIER_NAMES,
    IdentifierTeacher,
    PpoAdapterConfig,
    PpoParameterAdapter,
)

X0 = np.array([0.03, -0.02, 0.05, -0.1, 0.06, -0.12, 0.5, -1.0])
GOAL = np.array([0.1, 0.0])
U0 = np.array([0.3, -0.24])
CONFIG = PpoAdapterConfig(identifier=True, adapted=["mu_x", "mu_y"], step_bound=0.5,
                          smoothing=0.0, leak=0.0, update_every=25, prediction_error=True)


def diagnostics(mu_planned, mu_std):
    d = np.zeros(len(DIAGNOSTIC_NAMES))
    d[DIAGNOSTIC_NAMES.index("mu_planned")] = mu_planned
    d[DIAGNOSTIC_NAMES.index("mu_std")] = mu_std
    d[DIAGNOSTIC_NAMES.index("mu_estimate")] = 99.0  # Not observed: must not leak in.
    return d


@pytest.fixture(scope="module")
def model():
    return LearnedObjectTrayModel(PhysicsModelConfig(shape="cube", friction=0.1))


def make(model, config=CONFIG, policy=None):
    config = dataclasses.replace(config, use_external_action=policy is None)
    dut = PpoParameterAdapter(model, config, policy)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("object_state").FixValue(context, X0)
    dut.GetInputPort("goal").FixValue(context, GOAL)
    dut.GetInputPort("tilt_command").FixValue(context, U0)
    return dut, context


def test_the_observation_ends_with_the_identifiers_planned_mu_and_std(model):
    dut, context = make(model)
    assert dut.obs_dim == 12 * 4 + 10 + 2
    assert dut.observation_names()[-2:] == IDENTIFIER_NAMES
    dut.GetInputPort("friction_identification").FixValue(context, diagnostics(0.2, 0.01))
    dut.GetInputPort("action").FixValue(context, np.zeros(2))
    obs = dut.GetOutputPort("observation").Eval(context)
    # friction_max 1: 2 * 0.2 / 1 - 1 = -0.6; 0.01 / 0.05 = 0.2.
    np.testing.assert_allclose(obs[-2:], [-0.6, 0.2], rtol=0, atol=1e-15)
    # Without it the observation is the layout-v2 one, entry for entry.
    plain, plain_context = make(model, dataclasses.replace(CONFIG, identifier=False))
    assert not plain.HasInputPort("friction_identification")
    np.testing.assert_array_equal(
        obs[:-2], plain.GetOutputPort("observation").Eval(plain_context))


def test_the_std_entry_is_clipped_and_a_non_finite_estimate_skips_the_update(model):
    dut, context = make(model)
    dut.GetInputPort("action").FixValue(context, np.ones(2))
    dut.GetInputPort("friction_identification").FixValue(context, diagnostics(0.2, 5.0))
    obs = dut.GetOutputPort("observation").Eval(context)
    assert obs[-1] == CONFIG.observation_clip
    dut.GetInputPort("friction_identification").FixValue(context, diagnostics(math.nan, 0.01))
    psi0 = context.get_discrete_state(0).get_value().copy()
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_array_equal(context.get_discrete_state(0).get_value(), psi0)
    assert dut.GetOutputPort("diagnostics").Eval(context)[1] == 1.0  # num_skipped


def test_the_observation_spec_records_the_identifier_only_when_on():
    assert "identifier" not in PpoAdapterConfig().observation_spec()
    spec = CONFIG.observation_spec()
    assert spec["identifier"] is True and spec["identifier_std_scale"] == 0.05
    with pytest.raises(ValueError, match="identifier_std_scale"):
        PpoAdapterConfig(identifier_std_scale=0.0)
    with pytest.raises(ValueError, match="PpoAdapterConfig.identifier"):
        PpoAdapterConfig(identifier=1)


@pytest.mark.parametrize("target", [0.14, 0.25, 0.07, 0.06, 0.1])
def test_the_teacher_lands_psi_on_the_planned_mu_within_one_step(model, target):
    """From nominal mu 0.1, one update with the teacher's action puts mu_x and mu_y on the
    identifier's planned mu when its logit is within step_bound 0.5 (0.14, 0.07, 0.1);
    0.25 and 0.06 are 1.1 and 0.55 logit units away, so the update moves exactly
    step_bound towards them."""
    teacher = IdentifierTeacher(model, CONFIG)
    dut, context = make(model, policy=teacher)
    dut.GetInputPort("friction_identification").FixValue(context, diagnostics(target, 0.01))
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    psi = context.get_discrete_state(0).get_value()
    names = model.parameter_names()
    mu = psi[[names.index("mu_x"), names.index("mu_y")]]
    logit = lambda p: math.log(p / (1.0 - p))  # noqa: E731 (psi_max 1)
    if abs(logit(target) - logit(0.1)) <= 0.5:
        np.testing.assert_allclose(mu, [target, target], rtol=1e-12)
    else:
        step = math.copysign(0.5, logit(target) - logit(0.1))
        expected = 1.0 / (1.0 + math.exp(-(logit(0.1) + step)))
        np.testing.assert_allclose(mu, [expected, expected], rtol=1e-12)
    others = [i for i, n in enumerate(names) if n not in ("mu_x", "mu_y")]
    np.testing.assert_array_equal(psi[others], model.nominal_parameters()[others])


def test_the_teacher_compensates_the_leak_and_leaves_other_entries_alone(model):
    config = dataclasses.replace(CONFIG, leak=0.2, adapted=["drive_scale_x", "mu_x"])
    teacher = IdentifierTeacher(model, config)
    dut, context = make(model, config)
    dut.GetInputPort("friction_identification").FixValue(context, diagnostics(0.1, 0.01))
    obs = dut.GetOutputPort("observation").Eval(context)
    # At nominal psi and a planned mu equal to nominal, there is nothing to do.
    np.testing.assert_allclose(teacher(obs), [0.0, 0.0], rtol=0, atol=1e-12)
    # Away from nominal the leak would pull eta back by 0.2 (eta - eta_nominal): the
    # teacher adds it so that eta stays on the target.
    psi = model.nominal_parameters().copy()
    names = model.parameter_names()
    psi[names.index("mu_x")] = 0.2
    obs = obs.copy()
    start = config.frame_size * config.history
    obs[start:start + len(psi)] = 2.0 * psi / model.psi_max - 1.0
    obs[-2] = 2.0 * 0.2 - 1.0
    logit = lambda p: math.log(p / (1.0 - p))  # noqa: E731
    action = teacher(obs)
    assert action[0] == 0.0
    assert action[1] == pytest.approx(0.2 * (logit(0.2) - logit(0.1)) / 0.5, rel=1e-9)


def test_the_teacher_needs_the_identifier(model):
    with pytest.raises(ValueError, match="identifier"):
        IdentifierTeacher(model, dataclasses.replace(CONFIG, identifier=False))


def test_the_closed_loop_runs_the_identifier_beside_the_adapter():
    from dart_drake.closed_loop import MakeClosedLoop
    scenario = LoadScenario("lmpc_v10", scenario_text="{station: gimbal}")
    loop = MakeClosedLoop(scenario, "lmpc", external_action=True)
    names = [s.get_name() for s in loop.diagram.GetSystems()]
    assert "rls" in names and "ppo_adapter" in names
    assert loop.diagram.GetOutputPort("observation").size() == 60
    # teacher:identifier runs without a file, and says so when it cannot.
    teacher_scenario = LoadScenario(
        "lmpc_v10", scenario_text="{station: gimbal, ppo_adapter: {policy: "
                                  "'teacher:identifier'}}")
    loop = MakeClosedLoop(teacher_scenario, "lmpc")
    assert isinstance(loop.parameter_source.policy, IdentifierTeacher)
    with pytest.raises(ConfigError, match="teacher:identifier.*identifier: true"):
        MakeClosedLoop(LoadScenario("lmpc_v9", scenario_text="{station: gimbal, "
                                    "ppo_adapter: {policy: 'teacher:identifier'}}"), "lmpc")


def test_the_teacher_lmpc_follows_rmpcs_estimate_in_an_episode():
    """Gimbal, cube 1 kg, true mu 0.2, nominal 0.1 (paper protocol): LMPC running the
    teacher ends with mu_x within 10 % of the friction RLS's planned mu of the same loop,
    and with the object at the goal."""
    from dart_drake.closed_loop import MakeClosedLoop
    from dart_drake.episode import run_episode
    scenario = LoadScenario("lmpc_v10", scenario_text=(
        "{station: gimbal, duration: 5.0, goal: [0.08, 0.06], object: {friction: 0.2}, "
        "model: {protocol: paper}, ppo_adapter: {policy: 'teacher:identifier'}}"))
    loop = MakeClosedLoop(scenario, "lmpc")
    log = run_episode(scenario, "lmpc", loop=loop)
    assert log.status == "ok"
    names = loop.parameter_source.model.parameter_names()
    mu_final = log.parameters[-1, names.index("mu_x")]
    assert 0.15 <= mu_final <= 0.22, mu_final
    assert np.hypot(*(log.object_state[-1, :2] - [0.08, 0.06])) < 5e-3


def test_train_config_checks_the_teacher_settings():
    from dart_drake.rl.train import TrainConfig
    TrainConfig(teacher="identifier", timesteps=0).validate()  # The clone alone.
    with pytest.raises(ConfigError, match="--teacher"):
        TrainConfig(teacher="oracle").validate()
    with pytest.raises(ConfigError, match="--timesteps"):
        TrainConfig(timesteps=0).validate()
    with pytest.raises(ConfigError, match="bc_steps 0"):
        TrainConfig(teacher="identifier", bc_steps=0).validate()


def test_teacher_training_clones_the_teacher_before_ppo(tmp_path):
    """`train --teacher identifier` with no PPO steps: the policy is the clone, it records
    the cloning in its recipe, and the clone beats a constant action on the held-out
    samples (its mean squared error is below the variance of the teacher's actions)."""
    pytest.importorskip("stable_baselines3")
    from dart_drake.cli import main
    from dart_drake.systems.policy import load_policy
    argv = ["train", "--smoke", "--scenario", "lmpc_v10", "--teacher", "identifier",
            "--bc-steps", "128", "--timesteps", "0", "--out", str(tmp_path)]
    assert main(argv) == 0
    policy = load_policy(tmp_path / "policy.pt")
    cloning = policy.provenance["cloning"]
    assert cloning["teacher"] == "identifier" and cloning["env_steps"] == 128
    assert cloning["samples"] == 128 * 9  # the visited observations and 8 redrawn copies
    assert cloning["actor_test_mse"] < cloning["teacher_action_variance"]
    assert policy.provenance["timesteps_done"] == 0
    assert (tmp_path / "policy_clone.pt").exists()
    assert policy.metadata["observation"]["identifier"] is True and policy.obs_dim == 60


def test_train_with_the_teacher_refuses_an_adapter_that_does_not_observe_it(tmp_path, capsys):
    """One line, exit status 2, before any worker starts and with nothing written."""
    from dart_drake.cli import main
    out = tmp_path / "run"
    assert main(["train", "--smoke", "--scenario", "lmpc_v9", "--teacher", "identifier",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ppo_adapter.identifier false" in err[0], err
    assert not out.exists()
