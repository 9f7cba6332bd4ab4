"""ResidualObjectTrayModel: nominal + phi^T z, on float, AutoDiffXd and Expression."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.symbolic import Evaluate, Expression, Variable

from dart_drake.dynamics.physics import PhysicsModelConfig, PhysicsObjectTrayModel
from dart_drake.dynamics.residual import ResidualModelConfig, ResidualObjectTrayModel

#: A tilted, moving state (x, y, vx, vy, roll, pitch, roll_rate, pitch_rate) and a command.
X0 = np.array([0.03, -0.02, 0.05, -0.12, 0.08, -0.06, 0.3, -0.2])
U0 = np.array([0.1, 0.15])
Z_PAPER = np.array([-1.5, -0.4, 0.06, -0.8, 0.25, -0.05])
Z_AUTHORS = np.linspace(-0.7, 0.6, 14)


def _nominal(friction=0.1, shape="cube"):
    return PhysicsObjectTrayModel(PhysicsModelConfig(shape=shape, friction=friction))


def _model(features="paper", **kwargs):
    return ResidualObjectTrayModel(_nominal(**kwargs), ResidualModelConfig(features=features))


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    scale = np.array([0.15, 0.1, 0.3, 0.3, 0.3, 0.3, 1.0, 1.0])
    return rng.uniform(-1.0, 1.0, (n, 8)) * scale, rng.uniform(-0.4, 0.4, (n, 2))


@pytest.mark.parametrize("features", ["paper", "authors"])
@pytest.mark.parametrize("shape", ["cube", "cylinder", "sphere"])
def test_zero_z_equals_nominal_exactly(features, shape):
    nominal = _nominal(shape=shape)
    dut = ResidualObjectTrayModel(nominal, ResidualModelConfig(features=features))
    theta = nominal.nominal_parameters()
    for X, u in zip(*_states(20)):
        a = dut.object_acceleration(X, u, dut.nominal_parameters())
        assert a == nominal.object_acceleration(X, u, theta)
        np.testing.assert_array_equal(dut.nominal_acceleration(X, u), a)


def test_nominal_is_evaluated_at_its_fixed_wrong_parameters():
    nominal = _nominal(friction=0.1)
    wrong = nominal.nominal_parameters()
    wrong[nominal.parameter_index("mu")] = 0.2  # Friction off by 2x.
    dut = ResidualObjectTrayModel(nominal, nominal_parameters=wrong)
    np.testing.assert_array_equal(dut.nominal_model_parameters, wrong)
    a = dut.object_acceleration(X0, U0, np.zeros(6))
    assert a == nominal.object_acceleration(X0, U0, wrong)
    assert a != nominal.object_acceleration(X0, U0, nominal.nominal_parameters())


def test_paper_features_by_hand():
    dut = _model("paper")
    tx, ty = math.tanh(0.05 / 0.1), math.tanh(-0.12 / 0.1)
    phi_x, phi_y = dut.features(X0)
    assert phi_x.dtype == float and phi_y.dtype == float
    np.testing.assert_array_equal(phi_x, [0.05, tx, 1.0])
    np.testing.assert_array_equal(phi_y, [-0.12, ty, 1.0])
    ax0, ay0 = _nominal().object_acceleration(X0, U0, _nominal().nominal_parameters())
    ax, ay = dut.object_acceleration(X0, U0, Z_PAPER)
    assert ax == pytest.approx(ax0 - 1.5 * 0.05 - 0.4 * tx + 0.06, abs=1e-14)
    assert ay == pytest.approx(ay0 - 0.8 * -0.12 + 0.25 * ty - 0.05, abs=1e-14)
    dax, day = dut.residual_acceleration(X0, Z_PAPER)
    assert (dax, day) == pytest.approx((ax - ax0, ay - ay0), abs=1e-14)


def test_authors_features_by_hand():
    dut = _model("authors")
    tx, ty = math.tanh(0.5), math.tanh(-1.2)
    phi = [0.03, 0.05, -0.02, -0.12, tx, ty, 1.0]
    phi_x, phi_y = dut.features(X0)
    np.testing.assert_array_equal(phi_x, phi)
    np.testing.assert_array_equal(phi_y, phi)
    a0 = np.array(_nominal().object_acceleration(X0, U0, _nominal().nominal_parameters()))
    a = np.array(dut.object_acceleration(X0, U0, Z_AUTHORS))
    expected = a0 + [np.dot(phi, Z_AUTHORS[:7]), np.dot(phi, Z_AUTHORS[7:])]
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-14)


def test_tanh_smoothing_uses_eps():
    dut = ResidualObjectTrayModel(_nominal(), ResidualModelConfig(eps=0.02))
    assert dut.features(X0)[0][1] == math.tanh(0.05 / 0.02)


def test_parameter_names_bounds_and_sizes():
    paper = ResidualObjectTrayModel(_nominal(), ResidualModelConfig(z_bound=7.5))
    assert paper.num_parameters() == 6 and paper.num_features == 3
    assert paper.parameter_names() == (
        "z_x_v", "z_x_tanh", "z_x_bias", "z_y_v", "z_y_tanh", "z_y_bias")
    np.testing.assert_array_equal(paper.nominal_parameters(), np.zeros(6))
    np.testing.assert_array_equal(paper.parameter_lower_bounds(), np.full(6, -7.5))
    # damping_only (default): each axis's own velocity weight is <= 0.
    np.testing.assert_array_equal(paper.parameter_upper_bounds(), [0, 7.5, 7.5, 0, 7.5, 7.5])
    free = ResidualObjectTrayModel(_nominal(), ResidualModelConfig(z_bound=7.5,
                                                                   damping_only=False))
    np.testing.assert_array_equal(free.parameter_upper_bounds(), np.full(6, 7.5))
    assert paper.axis_slice("x") == slice(0, 3) and paper.axis_slice("y") == slice(3, 6)

    authors = _model("authors")
    assert authors.num_parameters() == 14 and authors.num_features == 7
    per_axis = ("px", "vx", "py", "vy", "tanh_vx", "tanh_vy", "bias")
    assert authors.parameter_names() == tuple(
        f"z_{j}_{f}" for j in ("x", "y") for f in per_axis)
    np.testing.assert_array_equal(authors.parameter_lower_bounds(), np.full(14, -50.0))
    upper = np.full(14, 50.0)
    upper[[1, 7 + 3]] = 0.0  # z_x_vx and z_y_vy
    np.testing.assert_array_equal(authors.parameter_upper_bounds(), upper)
    assert authors.parameter_index("z_y_tanh_vx") == 11


def test_servo_comes_from_the_nominal_model():
    nominal = PhysicsObjectTrayModel(PhysicsModelConfig(servo_natural_frequency=17.0,
                                                        servo_damping_ratio=0.7))
    dut = ResidualObjectTrayModel(nominal)
    assert dut.servo_natural_frequency == 17.0
    assert dut.servo_damping_ratio == 0.7
    assert dut.tilt_acceleration(X0, U0) == nominal.tilt_acceleration(X0, U0)
    Xdot = dut.continuous_dynamics(X0, U0, Z_PAPER)
    np.testing.assert_array_equal(Xdot[[0, 1, 4, 5]], X0[[2, 3, 6, 7]])
    np.testing.assert_array_equal(Xdot[6:], nominal.tilt_acceleration(X0, U0))


@pytest.mark.parametrize("features, z", [("paper", Z_PAPER), ("authors", Z_AUTHORS)])
def test_autodiff_gradients_match_finite_differences(features, z):
    dut = _model(features)
    n = z.size
    values = np.concatenate([X0, U0, z])
    ad = [AutoDiffXd(v, np.eye(values.size)[i]) for i, v in enumerate(values)]
    a = dut.object_acceleration(ad[:8], ad[8:10], ad[10:])
    J = ExtractGradient(np.array(a, dtype=object))
    np.testing.assert_array_equal(ExtractValue(np.array(a, dtype=object)).ravel(),
                                  dut.object_acceleration(X0, U0, z))

    def f(w):
        return np.array(dut.object_acceleration(w[:8], w[8:10], w[10:]))

    h = 1e-6
    J_fd = np.column_stack([(f(values + h * e) - f(values - h * e)) / (2 * h)
                            for e in np.eye(values.size)])
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-6)
    # Linear in z: the z-gradient is exactly the features.
    phi_x, phi_y = dut.features(X0)
    m = n // 2
    np.testing.assert_allclose(J[0, 10:10 + m], phi_x, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(J[0, 10 + m:], np.zeros(m))
    np.testing.assert_allclose(J[1, 10 + m:], phi_y, rtol=0, atol=1e-15)


@pytest.mark.parametrize("features, z", [("paper", Z_PAPER), ("authors", Z_AUTHORS)])
def test_symbolic_evaluation_equals_float(features, z):
    dut = _model(features)
    X_sym = [Variable(f"X{i}") for i in range(8)]
    u_sym = [Variable(f"u{i}") for i in range(2)]
    z_sym = [Variable(f"z{i}") for i in range(z.size)]
    a = dut.object_acceleration(X_sym, u_sym, z_sym)
    assert all(isinstance(e, Expression) for e in a)
    assert "tanh" in str(a[0]) and "tanh" in str(a[1])
    env = dict(zip(X_sym + u_sym + z_sym, np.concatenate([X0, U0, z])))
    values = Evaluate(np.array(a, dtype=object).reshape(2, 1), env).ravel()
    np.testing.assert_allclose(values, dut.object_acceleration(X0, U0, z),
                               rtol=1e-13, atol=1e-14)
    # Mixed: symbolic parameters with a float state, as the MPC's parameter port does.
    a_mixed = dut.object_acceleration(X0, U0, z_sym)
    values = Evaluate(np.array(a_mixed, dtype=object).reshape(2, 1),
                      dict(zip(z_sym, z))).ravel()
    np.testing.assert_allclose(values, dut.object_acceleration(X0, U0, z),
                               rtol=1e-13, atol=1e-14)


def test_discrete_step_adds_the_residual_to_the_velocity():
    dut = _model()
    dt = 0.002
    X1 = dut.discrete_step(X0, U0, Z_PAPER, dt, method="semi_implicit_euler")
    a = np.array(dut.object_acceleration(X0, U0, Z_PAPER))
    np.testing.assert_allclose((X1[2:4] - X0[2:4]) / dt, a, rtol=1e-12)
    np.testing.assert_allclose((X1[2:4] - X0[2:4]) / dt - dut.nominal_acceleration(X0, U0),
                               [f @ zj for f, zj in zip(dut.features(X0),
                                                        (Z_PAPER[:3], Z_PAPER[3:]))],
                               rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("kwargs, field", [
    (dict(features="rotational"), "features"),
    (dict(eps=0.0), "eps"),
    (dict(eps=-0.1), "eps"),
    (dict(eps=math.nan), "eps"),
    (dict(z_bound=0.0), "z_bound"),
    (dict(z_bound="big"), "z_bound"),
])
def test_bad_config_raises_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"ResidualModelConfig.{field}"):
        ResidualModelConfig(**kwargs)


def test_bad_nominal_parameters_raise():
    with pytest.raises(ValueError, match="nominal_parameters"):
        ResidualObjectTrayModel(_nominal(), nominal_parameters=[0.1, 1.0])
    theta = _nominal().nominal_parameters()
    theta[0] = math.inf
    with pytest.raises(ValueError, match="nominal_parameters"):
        ResidualObjectTrayModel(_nominal(), nominal_parameters=theta)


def test_bad_sizes_raise():
    dut = _model()
    with pytest.raises(ValueError, match="params"):
        dut.object_acceleration(X0, U0, np.zeros(5))
    with pytest.raises(ValueError, match="X"):
        dut.features(X0[:6])


def test_config_yaml_round_trip():
    config = yaml_load_typed(schema=ResidualModelConfig,
                             data="features: authors\neps: 0.05\nz_bound: 20.0\n")
    assert config == ResidualModelConfig(features="authors", eps=0.05, z_bound=20.0)
    assert yaml_load_typed(schema=ResidualModelConfig,
                           data=yaml_dump_typed(config)) == config
    # yaml_load_typed assigns fields after __post_init__, so the model validates again.
    bad = yaml_load_typed(schema=ResidualModelConfig, data="eps: -1.0\n")
    with pytest.raises(ValueError, match="ResidualModelConfig.eps"):
        ResidualObjectTrayModel(_nominal(), bad)
