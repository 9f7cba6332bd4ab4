"""Tests for dart_drake.dynamics.learned (LMPC model and its bounded logit-sigmoid map)."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.symbolic import Expression, Variable

from dart_drake.dynamics.learned import (
    DEFAULT_STEP_BOUND,
    PARAMETER_NAMES,
    LearnedModelConfig,
    LearnedObjectTrayModel,
    bounded_logit_step,
    eta_to_psi,
    logit,
    psi_to_eta,
    sigmoid,
)
from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.names import SHAPES

# Shape/friction-direction combinations of the physics model (cube has two friction laws).
VARIANTS = [("cube", "isotropic"), ("cube", "per_axis"), ("cylinder", "isotropic"),
            ("sphere", "isotropic")]
STATE_SCALE = np.array([0.15, 0.1, 0.3, 0.3, 0.5, 0.5, 3.0, 3.0])


def physics_config(shape, direction="isotropic"):
    # Off-default nominals so every parameter is exercised (Stribeck peak, damping).
    return PhysicsModelConfig(shape=shape, friction_direction=direction, friction=0.15,
                              stiction_ratio=1.6, stribeck_velocity=0.02,
                              viscous_damping=0.7, tanh_eps=0.03)


def random_states(rng, n):
    X = rng.uniform(-1.0, 1.0, (n, 8)) * STATE_SCALE
    u = rng.uniform(-0.6, 0.6, (n, 2))
    return X, u


def off_nominal_psi(model, rng):
    r = rng.uniform(0.05, 0.95, model.num_parameters())
    return r * model.psi_max


# ---- the map --------------------------------------------------------------------------------
def test_logit_sigmoid_known_values():
    assert logit(0.5) == 0.0
    assert sigmoid(0.0) == 0.5
    np.testing.assert_allclose(sigmoid([-800.0, 800.0]), [0.0, 1.0])  # no overflow
    assert float(psi_to_eta(1.0, 2.0)) == 0.0
    # psi = 1, psi_max = 2: eta = 0, so psi' = 2 sigmoid(d_eta), d_eta clipped to 0.02.
    np.testing.assert_allclose(bounded_logit_step([1.0], [5.0], [2.0]),
                               [2.0 / (1.0 + math.exp(-DEFAULT_STEP_BOUND))], rtol=1e-15)
    np.testing.assert_allclose(bounded_logit_step([1.0], [-0.01], [2.0]),
                               [2.0 / (1.0 + math.exp(0.01))], rtol=1e-15)


def test_round_trip_dense_grid():
    r_min = 1e-3
    psi_max = np.array([2.0, 1.0, 3.0, 0.5, 20.0, 1e-2])
    r = np.linspace(r_min, 1.0 - r_min, 20001)
    for m in psi_max:
        psi = r * m
        back = eta_to_psi(psi_to_eta(psi, m, r_min), m)
        np.testing.assert_allclose(back, psi, rtol=1e-12, atol=0)


@settings(max_examples=300, deadline=None)
@given(r=st.floats(1e-3, 1.0 - 1e-3), psi_max=st.floats(1e-3, 1e3))
def test_round_trip_property(r, psi_max):
    psi = r * psi_max
    assert abs(float(eta_to_psi(psi_to_eta(psi, psi_max), psi_max)) - psi) <= 1e-12 * psi


@settings(max_examples=500, deadline=None)
@given(r=st.floats(0.0, 1.0, exclude_min=True, exclude_max=True),
       psi_max=st.floats(1e-3, 1e3),
       d_eta=st.floats(-1e6, 1e6),
       step_bound=st.floats(0.0, 1.0),
       r_min=st.sampled_from([1e-6, 1e-3, 0.1]))
def test_step_stays_strictly_inside_and_is_bounded(r, psi_max, d_eta, step_bound, r_min):
    psi = r * psi_max
    new = float(bounded_logit_step([psi], [d_eta], [psi_max], step_bound, r_min)[0])
    assert 0.0 < new < psi_max
    # Every update lands inside the clip range of r (up to rounding) ...
    assert r_min * (1 - 1e-9) <= new / psi_max <= 1.0 - r_min * (1 - 1e-9)
    # ... and moves the (clipped) eta by at most step_bound.
    eta, eta_new = (float(psi_to_eta(p, psi_max, r_min)) for p in (psi, new))
    assert abs(eta_new - eta) <= step_bound + 1e-9
    # Beyond the bound, the step saturates exactly.
    if abs(d_eta) >= step_bound:
        saturated = bounded_logit_step([psi], [math.copysign(step_bound, d_eta)], [psi_max],
                                       step_bound, r_min)
        assert new == float(saturated[0])


def test_step_lifts_a_boundary_nominal_and_rejects_nan():
    # A zero nominal (e.g. viscous damping B = 0) is lifted to ~r_min psi_max.
    new = bounded_logit_step([0.0], [0.0], [20.0], 0.02, 1e-3)
    np.testing.assert_allclose(new, [0.02], rtol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        bounded_logit_step([1.0], [math.nan], [2.0])
    with pytest.raises(ValueError, match="entries"):
        bounded_logit_step([1.0, 1.0], [0.0], [2.0])


# ---- parameters and config ---------------------------------------------------------------
@pytest.mark.parametrize("shape", SHAPES)
def test_parameter_vector_names_nominals_bounds(shape):
    cfg = physics_config(shape)
    model = LearnedObjectTrayModel(cfg, LearnedModelConfig(friction_max=0.8))
    assert model.parameter_names() == PARAMETER_NAMES
    k = {"cube": 0.0, "cylinder": 0.5, "sphere": 0.4}[shape]
    np.testing.assert_array_equal(model.nominal_parameters(),
                                  [1.0, 1.0, 0.15, 0.15, 1.6, 0.02, 0.7, 0.7, 0.03, k])
    np.testing.assert_array_equal(model.psi_max, [2.0, 2.0, 0.8, 0.8, 3.0, 0.5, 20.0, 20.0,
                                                  0.5, 1.0])
    np.testing.assert_array_equal(model.parameter_upper_bounds(), model.psi_max)
    np.testing.assert_array_equal(model.parameter_lower_bounds(), np.zeros(10))
    np.testing.assert_allclose(model.normalized(model.nominal_parameters())[0], 0.5)
    assert (model.servo_natural_frequency, model.servo_damping_ratio) == (25.0, 0.9)


def test_config_validation_and_yaml():
    with pytest.raises(ValueError, match="friction_max"):
        LearnedModelConfig(friction_max=0.0)
    with pytest.raises(ValueError, match="r_min"):
        LearnedModelConfig(r_min=0.5)
    with pytest.raises(ValueError, match="mu_x.*psi_max"):
        LearnedObjectTrayModel(PhysicsModelConfig(friction=1.2))
    cfg = LearnedModelConfig(viscous_damping_max=5.0, r_min=1e-4)
    loaded = yaml_load_typed(schema=LearnedModelConfig, data=yaml_dump_typed(cfg))
    assert loaded == cfg
    # The model keeps its own copy of the configs.
    model = LearnedObjectTrayModel(PhysicsModelConfig(), cfg)
    cfg.viscous_damping_max = 1.0
    assert model.config.viscous_damping_max == 5.0
    assert model.logit_step(model.nominal_parameters(), np.zeros(10)).shape == (10,)


# ---- dynamics ------------------------------------------------------------------------------
@pytest.mark.parametrize("shape,direction", VARIANTS)
def test_nominal_psi_reproduces_physics_model(shape, direction):
    cfg = physics_config(shape, direction)
    physics, learned = PhysicsObjectTrayModel(cfg), LearnedObjectTrayModel(cfg)
    theta, psi = physics.nominal_parameters(), learned.nominal_parameters()
    rng = np.random.default_rng(7)
    X, u = random_states(rng, 300)
    X[:20, 2:4] = 0.0  # at rest: the friction branch at v = 0
    for Xi, ui in zip(X, u):
        expected = np.array(physics.object_acceleration(Xi, ui, theta))
        np.testing.assert_allclose(learned.object_acceleration(Xi, ui, psi), expected,
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(learned.discrete_step(Xi, ui, psi, 0.002),
                                   physics.discrete_step(Xi, ui, theta, 0.002),
                                   rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("shape", SHAPES)
def test_per_axis_parameters_act_on_their_axis(shape):
    model = LearnedObjectTrayModel(dataclasses.replace(physics_config(shape),
                                                       friction_law="tanh"))
    i = model.parameter_index
    g, k = 9.81, model.nominal_parameters()[i("rolling_inertia")]
    # Static tilted tray (command = tilt, no rates), object at the centre and at rest: only
    # gravity drives, friction (tanh(0) = 0) and damping vanish.
    roll, pitch = 0.1, -0.2
    X, u = [0.0, 0.0, 0.0, 0.0, roll, pitch, 0.0, 0.0], [roll, pitch]
    psi = model.nominal_parameters()
    psi[i("drive_scale_x")], psi[i("drive_scale_y")] = 1.5, 0.5
    ax, ay = model.object_acceleration(X, u, psi)
    gx, gy = g * math.sin(pitch), -g * math.cos(pitch) * math.sin(roll)
    rolls_x, rolls_y = shape == "sphere", shape != "cube"
    np.testing.assert_allclose(ax, 1.5 * gx / (1.0 + k if rolls_x else 1.0), rtol=1e-14)
    np.testing.assert_allclose(ay, 0.5 * gy / (1.0 + k if rolls_y else 1.0), rtol=1e-14)
    # Moving diagonally: each per-axis entry changes its own axis only (and none if the
    # shape does not use it).
    X = [0.0, 0.0, 0.05, -0.04, roll, pitch, 0.0, 0.0]
    base = np.array(model.object_acceleration(X, u, model.nominal_parameters()))
    uses_mu = {"cube": (True, True), "cylinder": (True, False), "sphere": (False, False)}[shape]
    for name, axis, used in (("mu_x", 0, uses_mu[0]), ("mu_y", 1, uses_mu[1]),
                             ("viscous_damping_x", 0, True), ("viscous_damping_y", 1, True)):
        p = model.nominal_parameters()
        p[i(name)] *= 1.5
        a = np.array(model.object_acceleration(X, u, p))
        assert a[1 - axis] == base[1 - axis], name
        assert (a[axis] != base[axis]) == used, name
        if used:  # more braking against the velocity
            assert (a[axis] - base[axis]) * X[2 + axis] < 0, name


def _random_point(shape, seed=3):
    model = LearnedObjectTrayModel(physics_config(shape))
    rng = np.random.default_rng(seed)
    X, u = random_states(rng, 1)
    return model, X[0], u[0], off_nominal_psi(model, rng)


def _acc(model, z):
    return np.array(model.object_acceleration(z[:8], z[8:10], z[10:]), dtype=float)


@pytest.mark.parametrize("shape", SHAPES)
def test_autodiff_matches_finite_differences(shape):
    model, X, u, psi = _random_point(shape)
    z = np.concatenate([X, u, psi])
    z_ad = InitializeAutoDiff(z).reshape(-1)
    a_ad = np.array(model.object_acceleration(z_ad[:8], z_ad[8:10], z_ad[10:]), dtype=object)
    assert isinstance(a_ad[0], AutoDiffXd)
    np.testing.assert_allclose(ExtractValue(a_ad).reshape(-1), _acc(model, z), rtol=1e-14)
    J = ExtractGradient(a_ad)
    J_fd = np.zeros_like(J)
    for j in range(z.size):
        h = 1e-6 * max(1.0, abs(z[j]))
        dz = np.zeros_like(z)
        dz[j] = h
        J_fd[:, j] = (_acc(model, z + dz) - _acc(model, z - dz)) / (2 * h)
    np.testing.assert_allclose(J, J_fd, rtol=1e-5, atol=1e-6)
    # Parameters a shape does not use have exactly zero sensitivity.
    unused = {"sphere": ("mu_x", "mu_y", "stiction_ratio", "stribeck_velocity", "tanh_eps"),
              "cylinder": ("mu_y",), "cube": ("rolling_inertia",)}[shape]
    for name in unused:
        assert np.all(J[:, 10 + model.parameter_index(name)] == 0.0), name


@pytest.mark.parametrize("shape,direction", VARIANTS)
def test_symbolic_equals_float(shape, direction):
    model = LearnedObjectTrayModel(physics_config(shape, direction))
    rng = np.random.default_rng(11)
    X, u = random_states(rng, 1)
    z = np.concatenate([X[0], u[0], off_nominal_psi(model, rng)])
    v = [Variable(f"z{j}") for j in range(z.size)]
    a_sym = model.object_acceleration(v[:8], v[8:10], v[10:])
    assert all(isinstance(a, Expression) for a in a_sym)
    env = {v[j]: z[j] for j in range(z.size)}
    np.testing.assert_allclose([a.Evaluate(env) for a in a_sym], _acc(model, z),
                               rtol=1e-12, atol=1e-14)
    # The whole RK4 step too, with psi symbolic and the state numeric (the MPC's use).
    step = model.discrete_step(z[:8], z[8:10], v[10:], 0.002)
    env_psi = {v[j]: z[j] for j in range(10, z.size)}
    np.testing.assert_allclose([e.Evaluate(env_psi) if isinstance(e, Expression) else e
                                for e in step],
                               model.discrete_step(z[:8], z[8:10], z[10:], 0.002),
                               rtol=1e-12, atol=1e-14)


def test_physics_config_is_copied():
    cfg = physics_config("cube")
    model = LearnedObjectTrayModel(cfg)
    cfg.friction = 0.9
    assert model.nominal_parameters()[model.parameter_index("mu_x")] == 0.15
    assert dataclasses.asdict(model.physics_config)["friction"] == 0.15
    assert model.shape == "cube" and model.r_min == 1e-3
