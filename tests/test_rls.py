"""RLS identification: the pure per-axis update, its guards, and the RlsEstimator system."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Sine, ZeroOrderHold

from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.dynamics.residual import ResidualModelConfig, ResidualObjectTrayModel
from dart_drake.systems.rls import (
    DIAGNOSTIC_NAMES,
    RecursiveLeastSquares,
    RlsEstimator,
    RlsEstimatorConfig,
    condition_covariance,
    rls_update,
)

EPS = 0.1
Z_AXIS = np.array([-1.2, -0.35, 0.08])  # damping 1/s, Coulomb-like m/s^2, bias m/s^2
Z_PAPER = np.array([-1.5, -0.4, 0.06, -0.8, 0.25, -0.05])
DT = 0.002


def _phi(v):
    return np.array([v, math.tanh(v / EPS), 1.0])


def _relative_error(z, z_true):
    return np.linalg.norm(z - z_true) / np.linalg.norm(z_true)


def _run(estimator, z_of_k, n, noise=0.0, seed=0):
    """Feeds n samples with v ~ U(-0.3, 0.3) m/s; returns the relative error after each."""
    rng = np.random.default_rng(seed)
    errors = np.empty(n)
    for k in range(n):
        phi = _phi(rng.uniform(-0.3, 0.3))
        z_true = z_of_k(k)
        estimator.update(phi, float(phi @ z_true) + noise * rng.standard_normal())
        errors[k] = _relative_error(estimator.z, z_true)
    return errors


def _first_sample_staying_below(errors, level=0.01):
    """1-based count of samples after which the error stays below ``level``."""
    above = np.nonzero(errors >= level)[0]
    return 0 if above.size == 0 else int(above[-1]) + 1


# ---- config --------------------------------------------------------------------------
def test_config_defaults_and_yaml_round_trip():
    c = RlsEstimatorConfig()
    assert (c.forgetting, c.p0, c.period, c.trace_max, c.p_min_eigenvalue, c.max_innovation,
            c.trace_bound, c.trace_reset_fraction, c.command_lag, c.clip_to_bounds) == (
        0.995, 1e3, 0.002, 1e4, 1e-9, 0.0, "cap_eigenvalues", 0.9, 1, True)
    loaded = yaml_load_typed(schema=RlsEstimatorConfig,
                             data="forgetting: 0.99\ntrace_bound: rescale\n"
                                  "clip_to_bounds: false\ncommand_lag: 2\n")
    assert loaded == RlsEstimatorConfig(forgetting=0.99, trace_bound="rescale",
                                        clip_to_bounds=False, command_lag=2)
    assert yaml_load_typed(schema=RlsEstimatorConfig, data=yaml_dump_typed(loaded)) == loaded


@pytest.mark.parametrize("kwargs, field", [
    (dict(forgetting=0.0), "forgetting"),
    (dict(forgetting=1.01), "forgetting"),
    (dict(p0=0.0), "p0"),
    (dict(period=-0.002), "period"),
    (dict(trace_max=0.0), "trace_max"),
    (dict(p_min_eigenvalue=-1e-9), "p_min_eigenvalue"),
    (dict(max_innovation=-1.0), "max_innovation"),
    (dict(max_innovation=math.inf), "max_innovation"),
    (dict(trace_bound="clip"), "trace_bound"),
    (dict(trace_reset_fraction=0.0), "trace_reset_fraction"),
    (dict(command_lag=-1), "command_lag"),
    (dict(command_lag=1.0), "command_lag"),
    (dict(clip_to_bounds=1), "clip_to_bounds"),
])
def test_bad_config_raises_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"RlsEstimatorConfig.{field}"):
        RlsEstimatorConfig(**kwargs)


def test_trace_max_must_leave_room_for_the_floor():
    with pytest.raises(ValueError, match="trace_max"):
        RecursiveLeastSquares(3, RlsEstimatorConfig(trace_max=1e-9, p_min_eigenvalue=1e-9))


# ---- the pure update -----------------------------------------------------------------
def test_one_update_is_the_papers_formula():
    P = np.array([[2.0, 0.5, 0.1], [0.5, 1.0, 0.2], [0.1, 0.2, 3.0]])
    z = np.array([0.3, -0.2, 0.1])
    phi = np.array([0.2, 0.9, 1.0])
    lam, target = 0.98, 0.7
    options = dict(forgetting=lam, trace_max=1e4, p_min_eigenvalue=1e-9)
    step = rls_update(z, P, phi, target, eig_lower_bound=np.linalg.eigvalsh(P).min(),
                      **options)
    K = P @ phi / (lam + phi @ P @ phi)
    np.testing.assert_allclose(step.z, z + K * (target - phi @ z), rtol=1e-15)
    np.testing.assert_allclose(step.P, (P - np.outer(K, phi @ P)) / lam, rtol=1e-14)
    assert step.innovation == target - phi @ z
    np.testing.assert_array_equal(step.P, step.P.T)
    assert not step.conditioned  # No guard needed: no eigendecomposition either.
    assert 0.0 < step.eig_lower_bound <= np.linalg.eigvalsh(step.P).min()
    # Without a bound the safe path runs the eigendecomposition; nothing to change in P.
    safe = rls_update(z, P, phi, target, **options)
    assert safe.conditioned
    np.testing.assert_array_equal(safe.P, step.P)
    np.testing.assert_array_equal(safe.z, step.z)


def test_max_innovation_clips_the_correction_not_the_reported_innovation():
    P, z, phi = np.eye(3), np.zeros(3), np.array([0.0, 0.0, 1.0])
    step = rls_update(z, P, phi, 10.0, forgetting=1.0, trace_max=1e4,
                      p_min_eigenvalue=1e-9, max_innovation=0.5)
    assert step.innovation == 10.0
    np.testing.assert_array_equal(step.z, [0.0, 0.0, 0.5 * 1.0 / 2.0])


def test_bounds_project_the_estimate():
    step = rls_update(np.zeros(3), 1e3 * np.eye(3), np.array([0.0, 0.0, 1.0]), 80.0,
                      forgetting=1.0, trace_max=1e4, p_min_eigenvalue=1e-9,
                      lower=np.full(3, -50.0), upper=np.full(3, 50.0))
    np.testing.assert_array_equal(step.z, [0.0, 0.0, 50.0])


def test_noise_free_converges_within_1_percent_in_60_samples():
    """Measured: the error stays below 1% from sample 40 on (seed 0, lambda 0.995)."""
    errors = _run(RecursiveLeastSquares(3), lambda k: Z_AXIS, 2000)
    assert _first_sample_staying_below(errors) <= 60
    assert errors[-1] < 1e-6


def test_small_noise_converges_within_1_percent_in_100_samples():
    """sigma_a = 0.002 m/s^2 (velocity noise ~1.4e-6 m/s at 2 ms), lambda 0.995."""
    errors = _run(RecursiveLeastSquares(3), lambda k: Z_AXIS, 5000, noise=0.002)
    assert _first_sample_staying_below(errors) <= 100
    assert np.sqrt(np.mean(errors[1000:] ** 2)) < 0.002


def test_noise_5x_larger_needs_slower_forgetting_and_400_samples():
    """sigma_a = 0.01 m/s^2: lambda 0.995 fluctuates around 1%; lambda 0.999 stays below
    1% from sample 293 on (measured)."""
    errors = _run(RecursiveLeastSquares(3), lambda k: Z_AXIS, 5000, noise=0.01)
    assert _first_sample_staying_below(errors) > 1000
    errors = _run(RecursiveLeastSquares(3, RlsEstimatorConfig(forgetting=0.999)),
                  lambda k: Z_AXIS, 5000, noise=0.01)
    assert _first_sample_staying_below(errors) <= 400


def test_tracks_a_step_in_z_within_1_percent_950_samples_after_it():
    """With lambda = 0.995 old data fade as lambda^n: 1% after ln(100)/0.005 = 919."""
    z_after = np.array([-0.6, -0.7, -0.1])
    errors = _run(RecursiveLeastSquares(3), lambda k: Z_AXIS if k < 2000 else z_after, 4000)
    after = errors[2000:]
    assert after[800] > 0.01  # Not faster than the forgetting factor allows...
    assert _first_sample_staying_below(after) <= 950  # ...and no slower.


def test_zero_excitation_keeps_P_spd_and_trace_bounded_over_1e5_updates():
    """Object at rest: phi = [0, 0, 1]. Unexcited directions grow as lambda^-k until the
    trace bound caps them; the bias direction keeps its forgetting (P_bias -> 1 - lambda)."""
    c = RlsEstimatorConfig()
    options = c.update_options()
    P, bound = c.initial_covariance(3)
    z = np.zeros(3)
    phi = np.array([0.0, 0.0, 1.0])
    num_conditioned = 0
    for k in range(100_000):
        z, P, _, bound, conditioned = rls_update(z, P, phi, 0.3, eig_lower_bound=bound,
                                                 **options)
        num_conditioned += conditioned
        if k % 997 == 0:
            np.testing.assert_array_equal(P, P.T)
            assert np.linalg.eigvalsh(P).min() >= max(bound, c.p_min_eigenvalue)
            assert np.trace(P) <= c.trace_max * (1 + 1e-12)
    np.testing.assert_array_equal(P, P.T)
    assert np.trace(P) <= c.trace_max * (1 + 1e-12)
    assert np.trace(P) >= c.trace_reset_fraction * c.trace_max * (1 - 1e-12)
    assert P[2, 2] == pytest.approx(1 - c.forgetting, rel=1e-6)
    np.testing.assert_array_equal(z[:2], [0.0, 0.0])
    assert z[2] == pytest.approx(0.3, abs=1e-12)
    # The hysteresis conditions P once per ~ln(1/0.9)/0.005 = 21 updates, not every one.
    assert 100_000 / 25 < num_conditioned < 100_000 / 19


def test_constant_excitation_keeps_P_spd_and_trace_bounded():
    """phi constant but not axis-aligned (v = 0.05 m/s held): 2e4 updates."""
    c = RlsEstimatorConfig()
    dut = RecursiveLeastSquares(3, c)
    phi = _phi(0.05)
    for k in range(20_000):
        dut.update(phi, 0.1)
        if k % 499 == 0:
            np.testing.assert_array_equal(dut.P, dut.P.T)
            assert np.linalg.eigvalsh(dut.P).min() >= max(dut.eig_lower_bound, 1e-9)
            assert np.trace(dut.P) <= c.trace_max * (1 + 1e-12)
    assert phi @ dut.z == pytest.approx(0.1, abs=1e-12)
    # The excited direction keeps lambda's memory: phi^T P phi ~ (1 - lambda) / ... > 0.
    assert np.linalg.eigvalsh(dut.P).min() > 1e-3


@pytest.mark.parametrize("trace_bound, samples", [("cap_eigenvalues", 950), ("rescale", None)])
def test_bias_step_after_5s_at_rest_is_tracked_only_with_capped_eigenvalues(
        trace_bound, samples):
    """After 1000 excited and 2500 resting samples the bias steps from 0.08 to 0.3 m/s^2.
    Capping the unexcited eigenvalues tracks it like lambda allows (919 samples); rescaling
    all of P cancels the forgetting and the bias is still off after 5000 samples."""
    dut = RecursiveLeastSquares(3, RlsEstimatorConfig(trace_bound=trace_bound))
    _run(dut, lambda k: Z_AXIS, 1000)
    rest = np.array([0.0, 0.0, 1.0])
    for _ in range(2500):
        dut.update(rest, Z_AXIS[2])
    errors = np.empty(5000)
    for k in range(5000):
        dut.update(rest, 0.3)
        errors[k] = abs(dut.z[2] - 0.3) / (0.3 - Z_AXIS[2])
    if samples is None:
        assert errors[-1] > 0.01
    else:
        assert _first_sample_staying_below(errors) <= samples


def test_non_finite_samples_are_skipped_by_the_pure_estimator():
    dut = RecursiveLeastSquares(3)
    _run(dut, lambda k: Z_AXIS, 10)
    z, P = dut.z.copy(), dut.P.copy()
    assert math.isnan(dut.update([math.nan, 0.0, 1.0], 0.1))
    assert math.isnan(dut.update(_phi(0.1), math.inf))
    np.testing.assert_array_equal(dut.z, z)
    np.testing.assert_array_equal(dut.P, P)
    assert (dut.num_updates, dut.num_skipped) == (10, 2)


@st.composite
def _covariances(draw):
    n = draw(st.sampled_from([3, 7]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = 10.0 ** rng.uniform(-14, 5, n) * rng.choice([-1.0, 1.0], n, p=[0.2, 0.8])
    return (Q * w) @ Q.T


@settings(max_examples=200, deadline=None)
@given(P=_covariances(), trace_bound=st.sampled_from(["cap_eigenvalues", "rescale"]))
def test_condition_covariance_guarantees_floor_and_trace(P, trace_bound):
    trace_max, floor = 1e4, 1e-9
    out = condition_covariance(P, trace_max, floor, trace_bound)
    np.testing.assert_array_equal(out, out.T)
    w = np.linalg.eigvalsh(out)
    scale = np.abs(w).max()
    assert w.min() >= floor - 1e-14 * scale
    assert w.sum() <= trace_max * (1 + 1e-12)
    w_in = np.linalg.eigvalsh(0.5 * (P + P.T))
    if w_in.min() >= floor and w_in.sum() <= trace_max:
        np.testing.assert_array_equal(out, 0.5 * (P + P.T))  # Nothing to guard.


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), forgetting=st.sampled_from([0.9, 0.995, 1.0]),
       excitation=st.sampled_from([0.0, 1e-3, 0.3]))
def test_carried_eigenvalue_bound_is_a_lower_bound(seed, forgetting, excitation):
    c = RlsEstimatorConfig(forgetting=forgetting)
    options = c.update_options()
    P, bound = c.initial_covariance(3)
    z = np.zeros(3)
    rng = np.random.default_rng(seed)
    for _ in range(300):
        phi = _phi(excitation * rng.uniform(-1.0, 1.0))
        z, P, _, bound, _ = rls_update(z, P, phi, rng.standard_normal(),
                                       eig_lower_bound=bound, **options)
        w = np.linalg.eigvalsh(P)
        assert bound <= w.min()
        assert w.min() >= c.p_min_eigenvalue * (1 - 1e-6)
        assert w.sum() <= c.trace_max * (1 + 1e-12)


# ---- the LeafSystem ------------------------------------------------------------------
def _residual_model(features="paper"):
    return ResidualObjectTrayModel(PhysicsObjectTrayModel(PhysicsModelConfig(friction=0.1)),
                                   ResidualModelConfig(features=features,
                                                       damping_only=False))


def _trajectory(model, z_true, n, seed=0):
    """n + 1 states of ``model`` with parameters z_true under a stabilising command with
    random excitation, stepped by semi-implicit Euler at the RLS period (so the finite
    difference of the velocities is the model's acceleration to rounding), and the n
    commands, us[k] applied over [t_k, t_k+1]."""
    rng = np.random.default_rng(seed)
    X = np.zeros(8)
    Xs, us = [X], []
    for k in range(n):
        if k % 25 == 0:
            excitation = rng.uniform(-0.15, 0.15, 2)
        # Pitch > 0 pushes the object to +x, roll > 0 to -y.
        u = np.clip([4 * X[1] + 2 * X[3] + excitation[0],
                     -4 * X[0] - 2 * X[2] + excitation[1]], -0.4, 0.4)
        X = model.discrete_step(X, u, z_true, DT, method="semi_implicit_euler")
        Xs.append(X)
        us.append(u)
    return np.array(Xs), np.array(us)


class _Fixture:
    def __init__(self, model=None, config=None):
        self.model = model or _residual_model()
        self.dut = RlsEstimator(self.model, config)
        self.context = self.dut.CreateDefaultContext()

    def feed(self, X, u):
        self.dut.GetInputPort("object_state").FixValue(self.context, X)
        self.dut.GetInputPort("tilt_command").FixValue(self.context, u)
        self.context.SetDiscreteState(self.dut.EvalUniquePeriodicDiscreteUpdate(self.context))

    def z(self):
        return self.dut.GetOutputPort("parameters").Eval(self.context)

    def diagnostics(self):
        return self.dut.GetOutputPort("diagnostics").Eval(self.context)


@pytest.mark.parametrize("features, n", [("paper", 6), ("authors", 14)])
def test_ports_and_initial_outputs(features, n):
    f = _Fixture(_residual_model(features))
    dut = f.dut
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "object_state", "tilt_command"]
    assert [dut.get_input_port(i).size() for i in range(2)] == [8, 2]
    assert [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())] == [
        "parameters", "diagnostics"]
    assert [dut.get_output_port(i).size() for i in range(2)] == [n, 6]
    assert len(DIAGNOSTIC_NAMES) == 6
    np.testing.assert_array_equal(f.z(), np.zeros(n))
    m = n // 2
    np.testing.assert_array_equal(f.diagnostics(), [0, 0, 1e3 * m, 1e3 * m, 0, 0])
    P_x, P_y = dut.get_covariances(f.context)
    np.testing.assert_array_equal(P_x, 1e3 * np.eye(m))
    np.testing.assert_array_equal(P_y, 1e3 * np.eye(m))
    event = dut.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (event.period_sec(), event.offset_sec()) == (0.002, 0.0)


def test_first_sample_only_stores_the_sample():
    f = _Fixture()
    X, u = np.arange(8) * 0.01, np.array([0.1, -0.2])
    f.feed(X, u)
    samples = f.context.get_discrete_state(f.dut.samples_state_index()).get_value()
    np.testing.assert_array_equal(samples, np.concatenate([X, u, [1.0]]))
    np.testing.assert_array_equal(f.z(), np.zeros(6))
    np.testing.assert_array_equal(f.diagnostics(), [0, 0, 3e3, 3e3, 0, 0])


def test_update_matches_the_pure_function():
    f = _Fixture()
    Xs, us = _trajectory(f.model, Z_PAPER, 3)
    f.feed(Xs[0], us[0])
    f.feed(Xs[1], us[1])
    c = RlsEstimatorConfig()
    target = (Xs[1][2:4] - Xs[0][2:4]) / DT - f.model.nominal_acceleration(Xs[0], us[0])
    P0, bound0 = c.initial_covariance(3)
    for j, (phi, s) in enumerate(zip(f.model.features(Xs[0]), (slice(0, 3), slice(3, 6)))):
        step = rls_update(np.zeros(3), P0, phi, target[j], eig_lower_bound=bound0,
                          lower=np.full(3, -50.0), upper=np.full(3, 50.0),
                          **c.update_options())
        np.testing.assert_array_equal(f.z()[s], step.z)
        np.testing.assert_array_equal(f.dut.get_covariances(f.context)[j], step.P)
        assert f.diagnostics()[j] == step.innovation
        assert f.diagnostics()[2 + j] == np.trace(step.P)
    assert tuple(f.diagnostics()[4:]) == (1.0, 0.0)


@pytest.mark.parametrize("bad_input", ["object_state", "tilt_command"])
@pytest.mark.parametrize("bad_value", [math.nan, math.inf])
def test_non_finite_input_leaves_z_and_P_unchanged_and_counts_the_skip(bad_input, bad_value):
    f = _Fixture()
    Xs, us = _trajectory(f.model, Z_PAPER, 22)
    for k in range(20):
        f.feed(Xs[k], us[k])
    dut, context = f.dut, f.context
    # Put a distinctive z into the state, as a lead would when restoring an estimate.
    z_set = np.linspace(-1, 1, 6)
    context.SetDiscreteState(dut.z_state_index(), z_set)
    before = [context.get_discrete_state(i).get_value().copy() for i in range(4)]

    X, u = Xs[20].copy(), us[20].copy()
    (X if bad_input == "object_state" else u)[1] = bad_value
    dut.GetInputPort("object_state").FixValue(context, X)
    dut.GetInputPort("tilt_command").FixValue(context, u)
    updated = dut.AllocateDiscreteVariables()
    dut.CalcForcedDiscreteVariableUpdate(context, updated)
    np.testing.assert_array_equal(updated.get_vector(0).get_value(), before[0])  # z
    np.testing.assert_array_equal(updated.get_vector(1).get_value(), before[1])  # P
    np.testing.assert_array_equal(updated.get_vector(2).get_value(),
                                  np.concatenate([before[2][:-1], [0.0]]))  # re-prime
    np.testing.assert_array_equal(updated.get_vector(3).get_value(),
                                  before[3] + [0, 0, 0, 0, 0, 1])
    context.SetDiscreteState(updated)
    np.testing.assert_array_equal(f.z(), z_set)
    np.testing.assert_array_equal(f.diagnostics(), before[3] + [0, 0, 0, 0, 0, 1])
    assert tuple(f.diagnostics()[4:]) == (19.0, 1.0)
    # The next finite sample only re-primes; the one after updates again.
    f.feed(Xs[20], us[20])
    assert tuple(f.diagnostics()[4:]) == (19.0, 1.0)
    np.testing.assert_array_equal(f.z(), z_set)
    f.feed(Xs[21], us[21])
    assert tuple(f.diagnostics()[4:]) == (20.0, 1.0)
    assert not np.array_equal(f.z(), z_set)


@pytest.mark.parametrize("features, z_true, samples", [
    ("paper", Z_PAPER, 200),  # measured: below 1% from sample 123 on
    ("authors", np.linspace(-0.7, 0.6, 14) * np.tile([1, 1, 1, 1, 0.3, 0.3, 0.1], 2), 700),
])
@pytest.mark.parametrize("lag", [0, 1, 2])
def test_recovers_known_residual_from_a_trajectory(features, z_true, samples, lag):
    """3000 samples (6 s at 2 ms) of nominal + known residual; the authors' 7 features
    need more excitation (measured: below 1% from sample 589 on). The command fed with X_k
    is us[k - 1 + lag], so that us[k - 1] drove X_k-1 -> X_k for every lag."""
    model = _residual_model(features)
    f = _Fixture(model, RlsEstimatorConfig(command_lag=lag))
    Xs, us = _trajectory(model, z_true, 3002)
    errors = np.empty(3000)
    for k in range(3000):
        f.feed(Xs[k], us[k - 1 + lag] if k - 1 + lag >= 0 else np.zeros(2))
        errors[k] = _relative_error(f.z(), z_true)
    assert _first_sample_staying_below(errors) <= samples + lag
    assert errors[-1] < 1e-6
    np.testing.assert_allclose(f.diagnostics()[:2], 0.0, atol=1e-8)
    assert tuple(f.diagnostics()[4:]) == (3000.0 - max(1, lag), 0.0)


@pytest.mark.parametrize("fed_lag, config_lag", [(1, 0), (0, 1), (1, 2)])
def test_mismatched_command_lag_biases_the_estimate(fed_lag, config_lag):
    model = _residual_model()
    f = _Fixture(model, RlsEstimatorConfig(command_lag=config_lag))
    Xs, us = _trajectory(model, Z_PAPER, 3002)
    for k in range(3000):
        f.feed(Xs[k], us[k - 1 + fed_lag] if k - 1 + fed_lag >= 0 else np.zeros(2))
    assert _relative_error(f.z(), Z_PAPER) > 0.01


class _ResidualModelPlant(LeafSystem):
    """Test stand-in for the station: steps a model by semi-implicit Euler every DT."""

    def __init__(self, model, params):
        super().__init__()
        self._model, self._params = model, np.asarray(params)
        self._u = self.DeclareVectorInputPort("tilt_command", 2)
        state = self.DeclareDiscreteState(8)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=DT, offset_sec=0.0,
                                                update=self._step)
        self.DeclareStateOutputPort("object_state", state)

    def _step(self, context, discrete_state):
        X = context.get_discrete_state_vector().value()
        discrete_state.set_value(self._model.discrete_step(
            X, self._u.Eval(context), self._params, DT, method="semi_implicit_euler"))


@pytest.mark.parametrize("delayed, lag, exact", [
    (None, 1, True), (None, 0, False), (None, 2, False),
    ("object_state", 2, True), ("object_state", 1, False),
    ("tilt_command", 0, True),
])
def test_command_lag_in_a_diagram_with_simultaneous_events(delayed, lag, exact):
    """Plant and estimator update at the same instants and read the same command signal,
    so the command read with X_k-1 drove X_k-1 -> X_k: lag 1. A ZeroOrderHold at the same
    period on the state path (what a sampled ObjectStateEstimator adds: a reader at t_k
    sees the sample of t_k-1) needs lag 2, one on the estimator's command path lag 0. A
    wrong lag leaves a bias of tens of percent."""
    model = _residual_model()
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", _ResidualModelPlant(model, Z_PAPER))
    command = builder.AddNamedSystem("command", Sine([0.2, 0.25], [7.0, 11.0], [0.0, 1.0]))
    rls = builder.AddNamedSystem("rls", RlsEstimator(model, RlsEstimatorConfig(command_lag=lag)))
    builder.Connect(command.get_output_port(0), plant.GetInputPort("tilt_command"))
    state, command_out = plant.GetOutputPort("object_state"), command.get_output_port(0)
    if delayed is not None:
        delay = builder.AddNamedSystem(
            "delay", ZeroOrderHold(DT, 8 if delayed == "object_state" else 2))
        builder.Connect(state if delayed == "object_state" else command_out,
                        delay.get_input_port())
        if delayed == "object_state":
            state = delay.get_output_port()
        else:
            command_out = delay.get_output_port()
    builder.Connect(command_out, rls.GetInputPort("tilt_command"))
    builder.Connect(state, rls.GetInputPort("object_state"))
    builder.ExportOutput(rls.GetOutputPort("parameters"), "parameters")
    builder.ExportOutput(rls.GetOutputPort("diagnostics"), "diagnostics")
    diagram = builder.Build()
    graph = diagram.GetGraphvizString()
    for name in ("object_state", "tilt_command", "parameters", "diagnostics"):
        assert name in graph
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3.0)
    context = simulator.get_context()
    error = _relative_error(diagram.GetOutputPort("parameters").Eval(context), Z_PAPER)
    if exact:
        assert error < 1e-5  # measured 4e-5 after 2 s, 2e-7 after 4 s (no delay, lag 1)
    else:
        assert error > 0.1
    # Events at t = 0, 0.002, ..., 2.998 (AdvanceTo(3.0) leaves the one at 3.0 pending):
    # 1500 samples, the first max(1, lag) only stored.
    np.testing.assert_array_equal(diagram.GetOutputPort("diagnostics").Eval(context)[4:],
                                  [1500.0 - max(1, lag), 0.0])


@pytest.mark.parametrize("mode, exact", [("measured", True), ("command", False)])
def test_measured_tilt_acceleration_needs_no_command(mode, exact):
    """With ``tilt_acceleration="measured"`` the servo acceleration comes from the tilt
    rates, so feeding a wrong command (zeros) still recovers z exactly; the "command" mode
    evaluates a_bar with the wrong Euler/servo terms and is biased."""
    model = _residual_model("paper")
    f = _Fixture(model, RlsEstimatorConfig(tilt_acceleration=mode))
    Xs, _ = _trajectory(model, Z_PAPER, 3002)
    for k in range(3000):
        f.feed(Xs[k], np.zeros(2))
    error = _relative_error(f.z(), Z_PAPER)
    if exact:
        assert error < 1e-6
    else:
        assert error > 1e-2


def test_min_speed_gates_each_axis():
    """The object slides along x only: with min_speed 0.01 m/s the y estimate never moves
    (and z_x does); with the gate off, the at-rest y samples are fitted too."""
    model = _residual_model("paper")
    rng = np.random.default_rng(3)

    def run(min_speed):
        f = _Fixture(model, RlsEstimatorConfig(min_speed=min_speed))
        for k in range(50):
            X = np.array([0.01 * k, 0.02, 0.05 + 0.01 * rng.standard_normal(), 0.0,
                          0.05, 0.1, 0.0, 0.0])
            f.feed(X, [0.05, 0.1])
        return f.z()

    gated, ungated = run(0.01), run(0.0)
    np.testing.assert_array_equal(gated[3:], 0.0)
    assert np.any(gated[:3] != 0.0)
    assert np.any(ungated[3:] != 0.0)


def test_onset_delay_skips_the_first_moving_updates_of_each_axis():
    """With onset_delay 10 ms (5 updates at 2 ms), an axis is fitted from its 6th
    consecutive moving update on, and a stop (below min_speed) re-arms the delay; the
    same samples with no delay are fitted at once."""
    model = _residual_model("paper")

    def run(onset_delay, speeds):
        f = _Fixture(model, RlsEstimatorConfig(min_speed=0.01, onset_delay=onset_delay))
        zs, moving = [], []
        for k, v in enumerate(speeds):
            f.feed(np.array([0.001 * k, 0.0, v, 0.0, 0.05, 0.1, 0.0, 0.0]), [0.05, 0.1])
            zs.append(f.z().copy())
            moving.append(f.context.get_discrete_state(
                f.dut.moving_state_index()).get_value()[0])
        return np.array(zs), moving

    # Sample 0 is only stored; the speed gate takes the larger speed of both samples, so
    # updates 1..9 pass it, 10 (two samples at rest) stops, and 11..18 pass it again.
    speeds = [0.05] * 9 + [0.0, 0.0] + [0.05] * 8
    delayed, moving = run(0.01, speeds)
    np.testing.assert_array_equal(moving, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0, 1, 2, 3, 4, 5,
                                           6, 7, 8])
    changed = [k for k in range(1, len(speeds)) if np.any(delayed[k] != delayed[k - 1])]
    assert changed == [6, 7, 8, 9, 16, 17, 18]
    undelayed, _ = run(0.0, speeds)
    changed = [k for k in range(1, len(speeds)) if np.any(undelayed[k] != undelayed[k - 1])]
    assert changed == [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14, 15, 16, 17, 18]


def test_new_config_fields_are_validated():
    with pytest.raises(ValueError, match="tilt_acceleration.*'servo'"):
        RlsEstimatorConfig(tilt_acceleration="servo")
    with pytest.raises(ValueError, match="min_speed.*-0.1"):
        RlsEstimatorConfig(min_speed=-0.1)
    with pytest.raises(ValueError, match="onset_delay.*-0.01"):
        RlsEstimatorConfig(onset_delay=-0.01)


def test_projection_uses_the_information_metric():
    """With correlated entries, the bound on entry 0 moves entry 1 along the correlation
    (the least-squares estimate with that bound active), unlike a plain clip."""
    from dart_drake.systems.rls import project_onto_bounds
    P = np.array([[2.0, 1.0], [1.0, 1.0]])
    lower, upper = np.array([-10.0, -10.0]), np.array([0.0, 10.0])
    z = project_onto_bounds(np.array([1.0, 3.0]), P, lower, upper)
    # z - P e_0 (z_0 - 0) / P_00 = (1, 3) - (2, 1) * 0.5 = (0, 2.5).
    np.testing.assert_allclose(z, [0.0, 2.5], rtol=0, atol=1e-15)
    # Diagonal P: exactly the clip; inside the box: unchanged.
    np.testing.assert_array_equal(
        project_onto_bounds(np.array([1.0, 30.0]), np.eye(2), lower, upper), [0.0, 10.0])
    np.testing.assert_array_equal(
        project_onto_bounds(np.array([-1.0, 3.0]), P, lower, upper), [-1.0, 3.0])


def test_bounded_estimate_stays_consistent_with_correlated_features():
    """A small residual 0.1 (v - 0.17) m/s^2 that wants z_v > 0, seen through nearly
    collinear features (v, tanh(v/eps), 1 while sliding one way at 0.1-0.25 m/s) with
    z_v <= 0: the estimate stays small (measured: |z| < 0.07), where a plain clip drifted
    to z = (-9.6, 5.0, -3.1)."""
    est = RecursiveLeastSquares(3, RlsEstimatorConfig(), lower=np.array([-50.0, -50, -50]),
                                upper=np.array([0.0, 50, 50]))
    rng = np.random.default_rng(0)
    for k in range(2000):
        v = 0.1 + 0.15 * (0.5 + 0.5 * math.sin(0.01 * k))
        est.update(np.array([v, math.tanh(v / 0.1), 1.0]),
                   0.1 * (v - 0.17) + 0.001 * rng.standard_normal())
    assert np.all(np.abs(est.z) < 0.2), est.z
