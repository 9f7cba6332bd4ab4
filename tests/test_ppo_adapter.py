"""Tests for dart_drake.systems.ppo_adapter and dart_drake.systems.policy."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dart_drake.dynamics.learned import LearnedObjectTrayModel
from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.rl.train import from_sb3
from dart_drake.systems import policy as policy_module
from dart_drake.systems.policy import (
    PolicyError,
    PolicyHandle,
    PolicyNetwork,
    load_policy,
    save_policy,
)
from dart_drake.systems.ppo_adapter import PpoAdapterConfig, PpoParameterAdapter

N_PSI, OBS_DIM = 10, 50  # default history 4: 10 * 4 + 10
X0 = np.array([0.03, -0.02, 0.05, -0.1, 0.06, -0.12, 0.5, -1.0])
GOAL = np.array([0.1, 0.0])
U0 = np.array([0.3, -0.24])
# A constant action, with entries beyond [-1, 1] to exercise the clip.
ACTION = np.array([0.5, -1.0, 3.0, -0.25, 0.0, 1.0, -2.0, 0.1, 0.75, -0.6])
# What constant_policy() returns: the network stores its bias in float32.
ACTION32 = ACTION.astype(np.float32).astype(float)


@pytest.fixture(scope="module")
def model():
    return LearnedObjectTrayModel(PhysicsModelConfig(shape="cube", friction=0.1))


def constant_policy(action=ACTION, obs_dim=OBS_DIM, parameter_names=None, **metadata):
    """A PolicyHandle whose weights are zero and whose action_net bias is ``action``."""
    net = PolicyNetwork(obs_dim, len(action))
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.action_net.bias.copy_(torch.tensor(action, dtype=torch.float32))
    names = parameter_names or list(LearnedObjectTrayModel().parameter_names())
    return PolicyHandle(net, {"parameter_names": names, **metadata})


def random_policy(seed=0, obs_dim=OBS_DIM, **metadata):
    torch.manual_seed(seed)
    net = PolicyNetwork(obs_dim, N_PSI)
    names = list(LearnedObjectTrayModel().parameter_names())
    return net, {"parameter_names": names, **metadata}


def fix_inputs(dut, context, X=X0, goal=GOAL, u=U0):
    dut.GetInputPort("object_state").FixValue(context, X)
    dut.GetInputPort("goal").FixValue(context, goal)
    dut.GetInputPort("tilt_command").FixValue(context, u)


def step(dut, context):
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))


def expected_psi(psi, action, psi_max, n_updates, step_bound=0.02, smoothing=0.5, r_min=1e-3):
    """The update rule written out scalar by scalar with ``math`` (independent of numpy)."""
    out, psi = [], list(psi)
    for _ in range(n_updates):
        new = []
        for p, a, m in zip(psi, action, psi_max):
            r = min(max(p / m, r_min), 1.0 - r_min)
            lim = math.log((1.0 - r_min) / r_min)
            eta = min(max(math.log(r / (1.0 - r)) + step_bound * min(max(a, -1.0), 1.0),
                          -lim), lim)
            new.append(smoothing * p + (1.0 - smoothing) * m / (1.0 + math.exp(-eta)))
        psi = new
        out.append(np.array(psi))
    return out


# ---- config and ports ------------------------------------------------------------------
def test_config_defaults_validation_and_yaml():
    c = PpoAdapterConfig()
    assert (c.update_every, c.period, c.history, c.step_bound, c.smoothing,
            c.use_external_action) == (8, 0.002, 4, 0.02, 0.5, False)
    assert c.update_period == pytest.approx(0.016)
    for field, value in (("update_every", 0), ("history", 1.5), ("period", 0.0),
                         ("smoothing", 1.0), ("step_bound", -0.1), ("tilt_scale", math.nan),
                         ("use_external_action", 1)):
        with pytest.raises(ValueError, match=field):
            PpoAdapterConfig(**{field: value})
    custom = PpoAdapterConfig(update_every=4, history=2, use_external_action=True)
    assert yaml_load_typed(schema=PpoAdapterConfig, data=yaml_dump_typed(custom)) == custom


def test_port_names_and_sizes(model):
    dut = PpoParameterAdapter(model, PpoAdapterConfig(), constant_policy())
    inputs = [(dut.get_input_port(i).get_name(), dut.get_input_port(i).size())
              for i in range(dut.num_input_ports())]
    outputs = [(dut.get_output_port(i).get_name(), dut.get_output_port(i).size())
               for i in range(dut.num_output_ports())]
    assert inputs == [("object_state", 8), ("goal", 2), ("tilt_command", 2)]
    # closed_loop.py logs get_output_port(0) as the parameters.
    assert outputs == [("parameters", N_PSI), ("observation", OBS_DIM), ("diagnostics", 2)]
    assert (dut.obs_dim, dut.act_dim) == (OBS_DIM, N_PSI)
    assert len(dut.observation_names()) == OBS_DIM
    assert dut.observation_names()[:2] == ("ex[n-3]", "ey[n-3]")
    assert dut.observation_names()[30:32] == ("ex[n]", "ey[n]")
    assert dut.observation_names()[40] == "r_drive_scale_x"
    # parameters and diagnostics are held state; observation does not feed through action.
    assert not dut.HasDirectFeedthrough(0, 0)
    ext = PpoParameterAdapter(model, PpoAdapterConfig(use_external_action=True, history=2))
    assert [ext.get_input_port(i).get_name() for i in range(ext.num_input_ports())] == [
        "object_state", "goal", "tilt_command", "action"]
    assert ext.GetInputPort("action").size() == N_PSI
    assert ext.GetOutputPort("observation").size() == 10 * 2 + N_PSI
    assert not ext.HasDirectFeedthrough(3, 1)  # action -> observation
    assert ext.HasDirectFeedthrough(0, 1)  # object_state -> observation


def test_initial_state_is_nominal(model):
    dut = PpoParameterAdapter(model, PpoAdapterConfig(), constant_policy())
    context = dut.CreateDefaultContext()
    np.testing.assert_array_equal(dut.GetOutputPort("parameters").Eval(context),
                                  model.nominal_parameters())
    np.testing.assert_array_equal(dut.GetOutputPort("diagnostics").Eval(context), [0, 0])


def test_constructor_errors(model):
    with pytest.raises(ValueError, match="needs a policy"):
        PpoParameterAdapter(model, PpoAdapterConfig())
    with pytest.raises(TypeError, match="LearnedObjectTrayModel"):
        PpoParameterAdapter(PhysicsObjectTrayModel(), PpoAdapterConfig(), constant_policy())
    with pytest.raises(PolicyError, match="obs_dim 40 .* 50 entries"):
        PpoParameterAdapter(model, PpoAdapterConfig(), constant_policy(obs_dim=40))
    with pytest.raises(PolicyError,
                       match=r'ppo_adapter.adapted \["p0", .*\(adapter \["drive_scale_x", '):
        PpoParameterAdapter(model, PpoAdapterConfig(),
                            constant_policy(parameter_names=[f"p{i}" for i in range(10)]))
    spec = PpoAdapterConfig(position_scale=0.05).observation_spec()
    with pytest.raises(PolicyError, match=r"ppo_adapter.position_scale 0.05 \(adapter 0.1\)"):
        PpoParameterAdapter(model, PpoAdapterConfig(), constant_policy(observation=spec))
    # A matching spec is accepted.
    PpoParameterAdapter(model, PpoAdapterConfig(),
                        constant_policy(observation=PpoAdapterConfig().observation_spec()))


# ---- updates -------------------------------------------------------------------------------
@pytest.mark.parametrize("smoothing,step_bound", [(0.5, 0.02), (0.25, 0.3), (0.0, 0.02)])
def test_constant_policy_gives_the_hand_computed_psi_sequence(model, smoothing, step_bound):
    dut = PpoParameterAdapter(model, PpoAdapterConfig(smoothing=smoothing,
                                                      step_bound=step_bound),
                              constant_policy())
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    expected = expected_psi(model.nominal_parameters(), ACTION32, model.psi_max, 6,
                            step_bound=step_bound, smoothing=smoothing)
    for n, psi in enumerate(expected, start=1):
        step(dut, context)
        got = dut.GetOutputPort("parameters").Eval(context)
        np.testing.assert_allclose(got, psi, rtol=1e-14, atol=0)
        np.testing.assert_array_equal(dut.GetOutputPort("diagnostics").Eval(context), [n, 0])
    # First entry by hand: drive_scale_x = 1 of 2 (eta = 0), a = 0.5: d_eta = step_bound / 2.
    first = smoothing * 1.0 + (1 - smoothing) * 2.0 / (1.0 + math.exp(-step_bound / 2))
    np.testing.assert_allclose(expected[0][0], first, rtol=1e-15)
    # B_x starts at its nominal 0 (boundary) and is lifted toward r_min psi_max = 0.02.
    assert 0.0 < got[6] <= 0.02 * (1 + 1e-12)
    if step_bound == 0.02:
        assert got[6] == pytest.approx(0.02 * (1 - smoothing**6), rel=1e-2)


def test_adapted_subset_moves_only_those_entries(model):
    """``adapted``: act_dim is the subset's size, its entries follow the hand-computed
    sequence, every other entry keeps its nominal value bit for bit (even B_x = 0 on the
    boundary, which a full update would lift)."""
    names = ["mu_x", "mu_y", "drive_scale_x"]
    action = np.array([0.5, -1.0, 3.0])
    config = PpoAdapterConfig(adapted=names, smoothing=0.0)
    dut = PpoParameterAdapter(model, config, constant_policy(
        action, parameter_names=["drive_scale_x", "mu_x", "mu_y"]))
    assert dut.act_dim == 3 and dut.adapted_names == ("drive_scale_x", "mu_x", "mu_y")
    assert dut.obs_dim == OBS_DIM  # The observation still holds all of psi.
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    idx = [model.parameter_index(n) for n in ("drive_scale_x", "mu_x", "mu_y")]
    a32 = action.astype(np.float32).astype(float)
    expected = expected_psi(model.nominal_parameters()[idx], a32, model.psi_max[idx], 4,
                            smoothing=0.0)
    nominal = model.nominal_parameters()
    for psi in expected:
        step(dut, context)
        got = dut.GetOutputPort("parameters").Eval(context)
        np.testing.assert_allclose(got[idx], psi, rtol=1e-14, atol=0)
        others = np.setdiff1d(np.arange(N_PSI), idx)
        np.testing.assert_array_equal(got[others], nominal[others])
    with pytest.raises(PolicyError, match=r'ppo_adapter.adapted \["drive_scale_x", '
                                          r'"drive_scale_y", "mu_x", .*\(adapter '
                                          r'\["drive_scale_x", "mu_x", "mu_y"\]\)'):
        PpoParameterAdapter(model, config, constant_policy())
    with pytest.raises(ValueError, match="adapted.*'mass'"):
        PpoParameterAdapter(model, PpoAdapterConfig(adapted=["mass"]), constant_policy())


def test_observation_layout_and_history(model):
    seen = []

    def recording_policy(obs):
        seen.append(np.array(obs))
        return np.zeros(N_PSI)

    dut = PpoParameterAdapter(model, PpoAdapterConfig(), recording_policy)
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    frame0 = np.concatenate([(X0[:2] - GOAL) / 0.1, X0[2:4] / 0.2, X0[4:6] / 0.6,
                             X0[6:8] / 5.0, U0 / 0.6])
    r0 = 2.0 * model.nominal_parameters() / model.psi_max - 1.0
    preview = dut.GetOutputPort("observation").Eval(context)
    np.testing.assert_allclose(preview, np.concatenate([np.tile(frame0, 4), r0]), rtol=1e-15)
    step(dut, context)
    np.testing.assert_array_equal(seen[0], preview)  # the port shows what the policy sees
    X1, U1 = X0 + 0.01, np.array([7.0, -0.1])  # 7 rad / 0.6 clips to observation_clip 10
    fix_inputs(dut, context, X=X1, u=U1)
    frame1 = np.concatenate([(X1[:2] - GOAL) / 0.1, X1[2:4] / 0.2, X1[4:6] / 0.6,
                             X1[6:8] / 5.0, [10.0, -0.1 / 0.6]])
    preview = dut.GetOutputPort("observation").Eval(context)
    step(dut, context)
    # psi moved by the zero action only through the lifted boundary entries.
    psi1 = expected_psi(model.nominal_parameters(), np.zeros(N_PSI), model.psi_max, 1)[0]
    r1 = 2.0 * psi1 / model.psi_max - 1.0
    np.testing.assert_allclose(seen[1], np.concatenate([np.tile(frame0, 3), frame1, r1]),
                               rtol=1e-14)
    np.testing.assert_array_equal(seen[1], preview)
    assert frame1[8] == 10.0


def test_updates_only_every_k_plant_steps(model):
    k, dt = 8, 0.002
    dut = PpoParameterAdapter(model, PpoAdapterConfig(update_every=k, period=dt),
                              constant_policy())
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    fix_inputs(dut, context)
    simulator.Initialize()
    expected = [model.nominal_parameters()] + expected_psi(
        model.nominal_parameters(), ACTION32, model.psi_max, 5)
    for j in range(5 * k):
        simulator.AdvanceTo((j + 0.5) * dt)  # mid-step, away from event-time rounding
        n = j // k + 1  # updates at t = 0, k dt, 2 k dt, ...
        assert dut.GetOutputPort("diagnostics").Eval(context)[0] == n, j
        np.testing.assert_allclose(dut.GetOutputPort("parameters").Eval(context),
                                   expected[n], rtol=1e-14)


def test_external_action_mode_uses_the_action_port(model):
    def must_not_run(obs):
        raise AssertionError("the policy must not run in external-action mode")

    dut = PpoParameterAdapter(model, PpoAdapterConfig(use_external_action=True, smoothing=0.0),
                              must_not_run)
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    action = -0.5 * ACTION
    dut.GetInputPort("action").FixValue(context, action)
    step(dut, context)
    np.testing.assert_allclose(
        dut.GetOutputPort("parameters").Eval(context),
        expected_psi(model.nominal_parameters(), action, model.psi_max, 1, smoothing=0.0)[0],
        rtol=1e-14)
    # A non-finite action skips the update and counts it.
    before = np.array(dut.GetOutputPort("parameters").Eval(context))
    dut.GetInputPort("action").FixValue(context, np.full(N_PSI, np.nan))
    step(dut, context)
    np.testing.assert_array_equal(dut.GetOutputPort("parameters").Eval(context), before)
    np.testing.assert_array_equal(dut.GetOutputPort("diagnostics").Eval(context), [1, 1])


def test_non_finite_inputs_skip_the_update(model):
    dut = PpoParameterAdapter(model, PpoAdapterConfig(), constant_policy())
    context = dut.CreateDefaultContext()
    for port, bad in (("object_state", np.r_[np.nan, X0[1:]]), ("goal", [np.inf, 0.0]),
                      ("tilt_command", [0.0, np.nan])):
        fix_inputs(dut, context)
        dut.GetInputPort(port).FixValue(context, bad)
        step(dut, context)
    np.testing.assert_array_equal(dut.GetOutputPort("parameters").Eval(context),
                                  model.nominal_parameters())
    np.testing.assert_array_equal(dut.GetOutputPort("diagnostics").Eval(context), [0, 3])
    fix_inputs(dut, context)
    step(dut, context)
    np.testing.assert_allclose(
        dut.GetOutputPort("parameters").Eval(context),
        expected_psi(model.nominal_parameters(), ACTION32, model.psi_max, 1)[0], rtol=1e-14)
    np.testing.assert_array_equal(dut.GetOutputPort("diagnostics").Eval(context), [1, 3])


def test_psi_stays_inside_bounds_under_saturated_actions(model):
    dut = PpoParameterAdapter(model, PpoAdapterConfig(step_bound=1.0, smoothing=0.0),
                              constant_policy(action=np.tile([1e3, -1e3], 5)))
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    for _ in range(50):
        step(dut, context)
    psi = dut.GetOutputPort("parameters").Eval(context)
    r = psi / model.psi_max
    np.testing.assert_allclose(r, np.tile([1 - 1e-3, 1e-3], 5), rtol=1e-9)
    assert np.all((psi > 0) & (psi < model.psi_max))


def test_diagram_wiring(model):
    builder = DiagramBuilder()
    dut = builder.AddNamedSystem("ppo_adapter", PpoParameterAdapter(
        model, PpoAdapterConfig(), constant_policy()))
    for name, value in (("object_state", X0), ("goal", GOAL), ("tilt_command", U0)):
        source = builder.AddNamedSystem(name + "_source", ConstantVectorSource(value))
        builder.Connect(source.get_output_port(0), dut.GetInputPort(name))
    builder.ExportOutput(dut.GetOutputPort("parameters"), "parameters")
    diagram = builder.Build()
    dot = diagram.GetGraphvizString()
    for needle in ("ppo_adapter", "object_state", "tilt_command", "parameters", "observation"):
        assert needle in dot
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.05)  # updates at 0, 16, 32, 48 ms
    psi = diagram.GetOutputPort("parameters").Eval(simulator.get_context())
    np.testing.assert_allclose(
        psi, expected_psi(model.nominal_parameters(), ACTION32, model.psi_max, 4)[-1],
        rtol=1e-14)


# ---- policy files --------------------------------------------------------------------------
def test_save_load_round_trip_is_identical(tmp_path):
    net, meta = random_policy(obs_mean=list(np.linspace(-1, 1, OBS_DIM)),
                              obs_std=list(np.linspace(0.5, 2, OBS_DIM)), obs_clip=5.0,
                              action_scale=0.5, info={"note": "test"})
    handle = PolicyHandle(net, meta)
    path = save_policy(tmp_path / "sub" / "policy.pt", net, meta)
    loaded = load_policy(path)
    assert loaded.path == path and loaded.metadata == handle.metadata
    assert loaded.metadata["info"] == {"note": "test"}
    assert (loaded.obs_dim, loaded.act_dim, loaded.metadata["hidden_sizes"]) == (
        OBS_DIM, N_PSI, [64, 64])
    torch_handle = load_policy(path, backend="torch")
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs = 3.0 * rng.standard_normal(OBS_DIM)
        np.testing.assert_array_equal(loaded(obs), handle(obs))
        np.testing.assert_array_equal(torch_handle(obs),
                                      PolicyHandle(net, meta, backend="torch")(obs))
        # The numpy path is the network itself (float64 vs float32).
        with torch.no_grad():
            x = np.clip((obs - np.array(meta["obs_mean"])) / np.array(meta["obs_std"]), -5, 5)
            reference = 0.5 * net(torch.tensor(x, dtype=torch.float32)).numpy()
        np.testing.assert_allclose(loaded(obs), reference, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(torch_handle(obs), reference, rtol=1e-6, atol=1e-7)
    # Re-saving a loaded handle keeps everything.
    again = load_policy(save_policy(tmp_path / "again.pt", loaded))
    np.testing.assert_array_equal(again(obs), loaded(obs))
    assert load_policy(loaded) is loaded


def test_missing_corrupt_and_mismatched_files_raise(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(PolicyError, match=f"{missing}.*not found"):
        load_policy(missing)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(PolicyError, match=str(corrupt)):
        load_policy(corrupt)
    net, meta = random_policy()
    good = save_policy(tmp_path / "good.pt", net, meta)
    payload = torch.load(good, weights_only=True)
    wrong = json.loads(payload["metadata"])
    wrong["obs_dim"] = 40
    payload["metadata"] = json.dumps(wrong)
    bad = tmp_path / "wrong_obs_dim.pt"
    torch.save(payload, bad)
    with pytest.raises(PolicyError, match=f"{bad}.*policy_net.0.weight.*'obs_dim': 40"):
        load_policy(bad)
    # A wrong obs_dim for the adapter names the file too.
    net40, meta40 = random_policy(obs_dim=40)
    path40 = save_policy(tmp_path / "obs40.pt", net40, meta40)
    with pytest.raises(PolicyError, match=f"{path40}.*obs_dim 40"):
        PpoParameterAdapter(LearnedObjectTrayModel(), PpoAdapterConfig(), load_policy(path40))
    for key, value, needle in (("format", "other", "not a dart_drake.policy"),
                               ("version", 99, "version"), ("metadata", "{not json", "JSON")):
        broken = dict(torch.load(good, weights_only=True), **{key: value})
        path = tmp_path / f"broken_{key}.pt"
        torch.save(broken, path)
        with pytest.raises(PolicyError, match=f"{path}.*{needle}"):
            load_policy(path)
    with pytest.raises(PolicyError, match="parameter_names"):
        save_policy(tmp_path / "x.pt", net, {"parameter_names": ["a"]})
    with pytest.raises(PolicyError, match="obs_std"):
        save_policy(tmp_path / "x.pt", net, dict(meta, obs_mean=[0.0] * OBS_DIM,
                                                 obs_std=[0.0] * OBS_DIM))


_side_effects = []


def _record_side_effect(*args):
    _side_effects.append(args)
    return "executed"


class _Exploit:
    def __reduce__(self):
        return (_record_side_effect, ("pwned",))


def test_loading_is_weights_only(tmp_path, monkeypatch):
    evil = tmp_path / "evil.pt"
    torch.save({"format": "dart_drake.policy", "version": 1, "metadata": "{}",
                "state_dict": {"x": _Exploit()}}, evil)
    with pytest.raises(PolicyError, match=f"{evil}.*safe"):
        load_policy(evil)
    assert _side_effects == []  # the pickled callable never ran
    calls = []
    real_load = torch.load

    def spy(*args, **kwargs):
        calls.append(kwargs)
        return real_load(*args, **kwargs)

    monkeypatch.setattr(policy_module.torch, "load", spy)
    net, meta = random_policy()
    load_policy(save_policy(tmp_path / "p.pt", net, meta))
    assert calls and all(c.get("weights_only") is True for c in calls)


def test_default_policy_path(tmp_path, monkeypatch):
    monkeypatch.setattr("dart_drake.parser.assets_dir", lambda: tmp_path)
    with pytest.raises(PolicyError, match="lmpc_policy.pt.*not found"):
        load_policy(None)
    net, meta = random_policy()
    save_policy(tmp_path / "policies" / "lmpc_policy.pt", net, meta)
    handle = load_policy()
    assert handle.path == tmp_path / "policies" / "lmpc_policy.pt"
    obs = np.ones(OBS_DIM)
    np.testing.assert_array_equal(handle(obs), PolicyHandle(net, meta)(obs))


def test_a_policy_of_other_settings_is_refused_naming_each_difference(tmp_path, model):
    """Every setting the policy was trained with that differs from the adapter's is named
    with both values (observation, adapted entries, update rule), however many there are;
    a setting the policy's file predates reads as its default."""
    trained = PpoAdapterConfig(use_external_action=True, update_every=25, step_bound=0.1,
                               smoothing=0.0, leak=0.1, history=3, prediction_error=True,
                               adapted=["mu_x", "mu_y"])
    metadata = PpoParameterAdapter(model, trained).policy_metadata()
    net = PolicyNetwork(metadata["obs_dim"], metadata["act_dim"])
    path = save_policy(tmp_path / "p.pt", net, metadata)
    # The same settings: accepted (the policy field is not a setting of the policy).
    dut = PpoParameterAdapter(model, dataclasses.replace(
        trained, use_external_action=False, policy="elsewhere.pt"), load_policy(path))
    assert dut.policy.path == path
    with pytest.raises(PolicyError) as error:
        PpoParameterAdapter(model, PpoAdapterConfig(), load_policy(path))
    message = str(error.value)
    assert str(path) in message
    for expected in ("ppo_adapter.prediction_error true (adapter false)",
                     "ppo_adapter.history 3 (adapter 4)",
                     'ppo_adapter.adapted ["mu_x", "mu_y"] (adapter ["drive_scale_x", ',
                     "ppo_adapter.update_every 25 (adapter 8)",
                     "ppo_adapter.step_bound 0.1 (adapter 0.02)",
                     "ppo_adapter.smoothing 0.0 (adapter 0.5)",
                     "ppo_adapter.leak 0.1 (adapter 0.0)"):
        assert expected in message, (expected, message)
    # Exactly those seven: the settings that agree are not listed.
    assert message.count("(adapter ") == 7, message
    # One difference alone is named alone.
    with pytest.raises(PolicyError, match=r"settings than this adapter's: ppo_adapter.leak "
                                          r"0.1 \(adapter 0.0\); use the scenario"):
        PpoParameterAdapter(model, dataclasses.replace(trained, use_external_action=False,
                                                       leak=0.0), load_policy(path))
    # An observation entry only the policy knows is a difference too.
    spec = dict(PpoAdapterConfig().observation_spec(), future_scale=2.0)
    with pytest.raises(PolicyError, match=r"ppo_adapter.future_scale 2.0 \(adapter null\)"):
        PpoParameterAdapter(model, PpoAdapterConfig(), constant_policy(observation=spec))
    # A file from before leak and excitation_speed were recorded was trained without them.
    old = dict(metadata, info={k: v for k, v in metadata["info"].items()
                               if k not in ("leak", "excitation_speed")})
    old_path = save_policy(tmp_path / "old.pt", net, old)
    with pytest.raises(PolicyError, match=r"ppo_adapter.leak 0.0 \(adapter 0.1\)"):
        PpoParameterAdapter(model, dataclasses.replace(trained, use_external_action=False),
                            load_policy(old_path))


def test_provenance_is_kept_and_reads_as_none_where_a_file_has_none(tmp_path):
    net, meta = random_policy()
    recipe = {"command": ["dart-drake", "train", "--smoke"], "seed": 3,
              "versions": {"torch": "x"}}
    path = save_policy(tmp_path / "p.pt", net, dict(meta, provenance=recipe))
    loaded = load_policy(path)
    assert loaded.provenance == recipe
    loaded.provenance["seed"] = 4  # a copy
    assert loaded.provenance["seed"] == 3
    assert load_policy(save_policy(tmp_path / "plain.pt", net, meta)).provenance is None
    with pytest.raises(PolicyError, match="provenance"):
        save_policy(tmp_path / "bad.pt", net, dict(meta, provenance=["not", "a", "mapping"]))


@pytest.mark.parametrize("path", ["lmpc_v9/lmpc_policy.pt", "lmpc_v1/lmpc_policy.pt",
                                  "lmpc_v4/lmpc_policy.pt"])
def test_the_shipped_policies_predate_provenance_and_still_load(path):
    from dart_drake.parser import assets_dir
    handle = load_policy(assets_dir() / "policies" / path)
    assert handle.provenance is None and "provenance" not in handle.metadata
    assert handle.metadata["info"]["update_every"] == 25


def test_adapter_runs_a_loaded_policy_like_the_handle(tmp_path, model):
    dut0 = PpoParameterAdapter(model, PpoAdapterConfig(use_external_action=True))
    net, _ = random_policy(seed=4)
    path = save_policy(tmp_path / "p.pt", net, dut0.policy_metadata(run="unit-test"))
    handle = load_policy(path)
    assert handle.metadata["info"]["run"] == "unit-test"
    dut = PpoParameterAdapter(model, PpoAdapterConfig(), handle)
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    obs = dut.GetOutputPort("observation").Eval(context)
    step(dut, context)
    np.testing.assert_allclose(
        dut.GetOutputPort("parameters").Eval(context),
        expected_psi(model.nominal_parameters(), handle(obs), model.psi_max, 1)[0], rtol=1e-14)


def test_from_sb3_copies_the_actor():
    pytest.importorskip("stable_baselines3")
    gym = pytest.importorskip("gymnasium")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    class Env(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (12,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (N_PSI,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(12, np.float32), {}

        def step(self, action):
            return np.zeros(12, np.float32), 0.0, True, False, {}

    names = list(LearnedObjectTrayModel().parameter_names())
    venv = VecNormalize(DummyVecEnv([Env]), norm_reward=False)
    venv.obs_rms.mean = np.linspace(-1, 1, 12)
    venv.obs_rms.var = np.linspace(0.5, 2, 12)
    for kwargs in ({}, {"policy_kwargs": {"net_arch": [32], "activation_fn": torch.nn.ReLU}}):
        ppo = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu", **kwargs)
        with torch.no_grad():  # non-trivial biases so the copy is fully checked
            for p in ppo.policy.parameters():
                p.add_(0.1 * torch.randn_like(p))
        handle = from_sb3(ppo, {"parameter_names": names}, vec_normalize=venv)
        arch = {k: handle.metadata[k] for k in ("hidden_sizes", "activation")}
        assert arch == ({"hidden_sizes": [64, 64], "activation": "tanh"} if not kwargs else
                        {"hidden_sizes": [32], "activation": "relu"})
        rng = np.random.default_rng(2)
        for _ in range(3):
            obs = 2.0 * rng.standard_normal(12)
            normalized = venv.normalize_obs(obs.astype(np.float32)[None])
            with torch.no_grad():
                mean = ppo.policy.get_distribution(
                    torch.as_tensor(normalized, dtype=torch.float32)).distribution.mean
            np.testing.assert_allclose(handle(obs), mean.numpy()[0], rtol=1e-4, atol=1e-5)
    ppo_bad = PPO("MlpPolicy", DummyVecEnv([Env]), n_steps=16, batch_size=16, device="cpu",
                  use_sde=True)
    with pytest.raises(PolicyError, match="DiagGaussian"):
        from_sb3(ppo_bad, {"parameter_names": names})


# ---- observation layout v2: the model's prediction error ---------------------------------
def test_prediction_error_frames_hold_the_models_one_step_error(model):
    """Layout v2: every frame ends with (v - v_pred) / Es, where v_pred is the model's RK4
    step over one update period from the previous update's state, under the command held
    since then and the psi in force since then; 0 at the first update."""
    seen = []

    def recording_policy(obs):
        seen.append(np.array(obs))
        return np.zeros(N_PSI)

    config = PpoAdapterConfig(prediction_error=True, prediction_error_scale=0.02)
    assert config.frame_size == 12
    dut = PpoParameterAdapter(model, config, recording_policy)
    assert dut.obs_dim == 12 * 4 + N_PSI
    names = dut.observation_names()
    assert names[10:12] == ("evx[n-3]", "evy[n-3]") and names[46:48] == ("evx[n]", "evy[n]")
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    step(dut, context)
    frame0 = seen[0][:12]
    np.testing.assert_array_equal(frame0[10:], [0.0, 0.0])
    psi0 = dut.GetOutputPort("parameters").Eval(context).copy()

    X1 = X0 + np.array([0.002, -0.001, 0.03, 0.01, 0.0, 0.0, 0.0, 0.0])
    U1 = np.array([0.2, -0.1])
    fix_inputs(dut, context, X=X1, u=U1)
    preview = dut.GetOutputPort("observation").Eval(context)
    step(dut, context)
    np.testing.assert_array_equal(seen[1], preview)
    # The prediction written out: the model's own step with the MPC's smoothing of psi.
    dt = config.update_period
    predicted = model.discrete_step(X0, U1, model.parameters_for_step(psi0, dt, "rk4"), dt,
                                    "rk4")
    error = (X1[2:4] - np.array(predicted[2:4], dtype=float)) / 0.02
    np.testing.assert_allclose(seen[1][46:48], error, rtol=1e-12)
    assert np.all(np.abs(error) > 0.1)  # a real signal, not a zero by construction
    np.testing.assert_array_equal(seen[1][24:36], frame0)  # frame 0 shifted along
    # A state the model predicts exactly gives no error.
    exact = np.array(model.discrete_step(
        X1, U1, model.parameters_for_step(dut.GetOutputPort("parameters").Eval(context), dt,
                                          "rk4"), dt, "rk4"), dtype=float)
    fix_inputs(dut, context, X=exact, u=U1)
    np.testing.assert_allclose(dut.GetOutputPort("observation").Eval(context)[46:48],
                               [0.0, 0.0], atol=1e-9)


def test_prediction_error_layout_is_part_of_the_policy_contract(tmp_path, model):
    """A v1 policy does not load into a v2 adapter (and back): obs_dim and layout differ."""
    v1 = PpoAdapterConfig()
    v2 = PpoAdapterConfig(prediction_error=True)
    assert v1.observation_spec()["layout"] == "dart_drake.ppo_adapter.v1"
    assert "prediction_error_scale" not in v1.observation_spec()
    assert v2.observation_spec()["layout"] == "dart_drake.ppo_adapter.v2"
    net, meta = random_policy(obs_dim=58)
    path = save_policy(tmp_path / "v2.pt", net, dict(meta, observation=v2.observation_spec()))
    PpoParameterAdapter(model, v2, load_policy(path))  # fits
    with pytest.raises(PolicyError, match=r"ppo_adapter.prediction_error true \(adapter "
                                          r"false\)"):
        PpoParameterAdapter(model, v1, load_policy(path))
    scaled = PpoAdapterConfig(prediction_error=True, prediction_error_scale=0.05)
    with pytest.raises(PolicyError, match=r"ppo_adapter.prediction_error_scale 0.02 \(adapter "
                                          r"0.05\)"):
        PpoParameterAdapter(model, scaled, load_policy(path))
    with pytest.raises(ValueError, match="prediction_error must be a bool"):
        PpoAdapterConfig(prediction_error="yes")
    with pytest.raises(ValueError, match="prediction_error_scale must be > 0"):
        PpoAdapterConfig(prediction_error_scale=0.0)


def test_prediction_error_restarts_at_zero_after_a_skipped_update(model):
    """A skipped update (non-finite input) leaves no state one period old to predict from:
    the next frame's error is 0, and the one after is a real one-period error again."""
    seen = []

    def recording_policy(obs):
        seen.append(np.array(obs))
        return np.zeros(N_PSI)

    dut = PpoParameterAdapter(model, PpoAdapterConfig(prediction_error=True), recording_policy)
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    step(dut, context)
    X1 = X0 + np.array([0.0, 0.0, 0.03, 0.01, 0.0, 0.0, 0.0, 0.0])
    fix_inputs(dut, context, X=np.full(8, np.nan))
    step(dut, context)  # skipped
    assert dut.GetOutputPort("diagnostics").Eval(context)[1] == 1
    assert len(seen) == 1
    fix_inputs(dut, context, X=X1)
    step(dut, context)
    np.testing.assert_array_equal(seen[1][46:48], [0.0, 0.0])
    fix_inputs(dut, context, X=X1 + np.array([0, 0, 0.02, 0, 0, 0, 0, 0]))
    step(dut, context)
    assert np.all(np.abs(seen[2][46:48]) > 0.1)


def test_excitation_dead_zone_holds_psi_only_while_nothing_can_be_learned(model):
    config = PpoAdapterConfig(smoothing=0.0, excitation_speed=0.01)
    dut = PpoParameterAdapter(model, config, constant_policy())
    nominal = model.nominal_parameters()
    moved = expected_psi(nominal, ACTION32, model.psi_max, 1, smoothing=0.0)[0]

    def run(X, u, updates):
        context = dut.CreateDefaultContext()
        fix_inputs(dut, context, X=X, u=u)
        psis = []
        for _ in range(updates):
            step(dut, context)
            psis.append(np.array(dut.GetOutputPort("parameters").Eval(context)))
        return psis, context

    # At rest on a level tray, and predicted at rest: held, though the updates ran.
    rest = np.r_[0.03, -0.02, np.zeros(6)]
    psis, context = run(rest, [0.0, 0.0], 3)
    for psi in psis:
        np.testing.assert_array_equal(psi, nominal)
    np.testing.assert_array_equal(dut.GetOutputPort("diagnostics").Eval(context), [3, 0])
    # At rest on a tray tilted 0.05 rad, below the model's mu 0.1: still predicted at rest.
    tilted = rest.copy()
    tilted[4] = 0.05
    psis, _ = run(tilted, [0.05, 0.0], 3)
    np.testing.assert_array_equal(psis[-1], nominal)
    # At rest on a tray tilted 0.2 rad, beyond it: the first update has no error yet (held),
    # the second sees the model predict sliding that did not happen and moves psi.
    steep = rest.copy()
    steep[4] = 0.2
    error = dut.prediction_error(steep, steep, [0.2, 0.0], nominal)
    assert np.hypot(*error) > 0.01
    psis, _ = run(steep, [0.2, 0.0], 2)
    np.testing.assert_array_equal(psis[0], nominal)
    np.testing.assert_allclose(psis[1], moved, rtol=1e-14)
    # A moving object moves psi from the first update on.
    psis, _ = run(X0, U0, 1)
    np.testing.assert_allclose(psis[0], moved, rtol=1e-14)
    # Off (the default): the same rest moves psi.
    off = PpoParameterAdapter(model, PpoAdapterConfig(smoothing=0.0), constant_policy())
    context = off.CreateDefaultContext()
    fix_inputs(off, context, X=rest, u=[0.0, 0.0])
    step(off, context)
    np.testing.assert_allclose(off.GetOutputPort("parameters").Eval(context), moved, rtol=1e-14)
    assert dut.policy_metadata()["info"]["excitation_speed"] == 0.01
    with pytest.raises(ValueError, match="excitation_speed.*-0.1"):
        PpoAdapterConfig(excitation_speed=-0.1)


def _leak_sequence(a, updates, step_bound=0.1, leak=0.1, mu0=0.1):
    """mu under a constant action with the leak, written out with ``math``."""
    eta0 = math.log(mu0 / (1.0 - mu0))
    eta, out = eta0, []
    for _ in range(updates):
        eta = eta + step_bound * min(max(a, -1.0), 1.0) - leak * (eta - eta0)
        out.append(1.0 / (1.0 + math.exp(-eta)))
    return out


def test_leak_holds_a_constant_action_at_a_bounded_offset(model):
    """With leak, eta_k+1 = eta_k + step_bound a - leak (eta_k - eta_nominal): a constant
    action settles at eta_nominal + step_bound a / leak instead of integrating to the bound."""
    names = ["mu_x", "mu_y"]
    config = PpoAdapterConfig(smoothing=0.0, step_bound=0.1, leak=0.1, adapted=names)
    action = np.array([0.5, -3.0])  # -3 is clipped to -1
    dut = PpoParameterAdapter(model, config, constant_policy(action, parameter_names=names))
    context = dut.CreateDefaultContext()
    fix_inputs(dut, context)
    nominal = model.nominal_parameters()
    i_x, i_y = (model.parameter_names().index(n) for n in names)
    want_x, want_y = _leak_sequence(0.5, 400), _leak_sequence(-1.0, 400)
    for k in range(400):
        step(dut, context)
        psi = np.array(dut.GetOutputPort("parameters").Eval(context))
        if k < 5 or k == 399:
            assert psi[i_x] == pytest.approx(want_x[k], rel=1e-12)
            assert psi[i_y] == pytest.approx(want_y[k], rel=1e-12)
        others = np.delete(np.arange(len(psi)), [i_x, i_y])
        np.testing.assert_array_equal(psi[others], nominal[others])
        eta = model.to_logit(psi)
        eta0 = model.to_logit(nominal)
        assert eta0[i_y] - 1.0 - 1e-12 <= eta[i_y] <= eta0[i_y]
        assert eta0[i_x] <= eta[i_x] <= eta0[i_x] + 0.5 + 1e-12
    # The fixed points: eta_nominal + 0.5 and eta_nominal - 1 (mu 0.155 and 0.039).
    assert psi[i_x] == pytest.approx(1 / (1 + math.exp(-(math.log(1 / 9) + 0.5))), rel=1e-9)
    assert psi[i_y] == pytest.approx(1 / (1 + math.exp(-(math.log(1 / 9) - 1.0))), rel=1e-9)
    # Without the leak the same action integrates far beyond (to mu_y = r_min psi_max).
    free = PpoParameterAdapter(model, dataclasses.replace(config, leak=0.0),
                               constant_policy(action, parameter_names=names))
    context = free.CreateDefaultContext()
    fix_inputs(free, context)
    for _ in range(400):
        step(free, context)
    assert free.GetOutputPort("parameters").Eval(context)[i_y] == pytest.approx(1e-3)
    for bad in (-0.1, 1.0, math.nan):
        with pytest.raises(ValueError, match="leak"):
            PpoAdapterConfig(leak=bad)


def test_policy_trained_with_another_update_rule_is_refused(tmp_path, model):
    names = ["mu_x", "mu_y"]
    trained = PpoAdapterConfig(smoothing=0.0, step_bound=0.1, leak=0.1, adapted=names,
                               use_external_action=True)
    net = PolicyNetwork(OBS_DIM, 2)
    meta = PpoParameterAdapter(model, trained).policy_metadata(run="unit-test")
    assert meta["info"]["leak"] == 0.1
    path = save_policy(tmp_path / "leaky.pt", net, meta)
    same = dataclasses.replace(trained, use_external_action=False)
    PpoParameterAdapter(model, same, load_policy(path))  # fits
    with pytest.raises(PolicyError, match=r"leak 0.1 \(adapter 0.0\)"):
        PpoParameterAdapter(model, dataclasses.replace(same, leak=0.0), load_policy(path))
    with pytest.raises(PolicyError, match=r"step_bound 0.1 \(adapter 0.2\).*use the scenario"):
        PpoParameterAdapter(model, dataclasses.replace(same, step_bound=0.2), load_policy(path))
    # A policy saved before leak / excitation_speed existed was trained with them off.
    old = {k: v for k, v in meta["info"].items() if k not in ("leak", "excitation_speed")}
    old_path = save_policy(tmp_path / "old.pt", net, dict(meta, info=old))
    PpoParameterAdapter(model, dataclasses.replace(same, leak=0.0), load_policy(old_path))
    with pytest.raises(PolicyError, match=r"leak 0.0 \(adapter 0.1\)"):
        PpoParameterAdapter(model, same, load_policy(old_path))
